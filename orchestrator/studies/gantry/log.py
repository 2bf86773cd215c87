"""The study's log line for the user (the lifted analysis of a case, a figure
that failed): shown even under ``--quiet``, since it is a result, not progress."""
from __future__ import annotations

import sys


def log(text: str) -> None:
    """One line for the user on stderr, beside the progress bar, flushed at once."""
    print(text, file=sys.stderr, flush=True)
