"""Checking the settings of the study's stages, and its log line."""
from __future__ import annotations

import sys


def check_settings(where: str, settings: dict | None, valid) -> dict:
    """A copy of ``settings``, after rejecting keys that are not in ``valid``.

    Parameters
    ----------
    where : str
        What the settings belong to, for the message (``gantry_report``).
    settings : dict or None
        The settings as given in the scenario.
    valid : iterable of str
        The keys the stage or function knows.

    Examples
    --------
    >>> check_settings("gantry_repeat", {"repeats": 2}, {"repeats", "iterations"})
    {'repeats': 2}
    >>> check_settings("gantry_repeat", {"repeat": 2}, {"repeats", "iterations"})
    Traceback (most recent call last):
    ...
    ValueError: gantry_repeat: unknown setting(s) ['repeat']; valid: iterations, repeats
    """
    s = dict(settings or {})
    bad = sorted(set(s) - set(valid))
    if bad:
        raise ValueError(f"{where}: unknown setting(s) {bad}; valid: {', '.join(sorted(valid))}")
    return s


def log(text: str) -> None:
    """One line for the user on stderr, beside the progress bar, flushed at once."""
    print(text, file=sys.stderr, flush=True)
