"""Imported once by a forkserver that starts Dask workers (``dispatch.FORKSERVER_PRELOAD``).

What :class:`orchestrator.sweeps.dispatch.WarmUp` does on each spawned worker,
done here once: every worker forked from the server has the engine library,
the campaign code and every study module (scipy, control, pymunk) loaded.
No FMU is unpacked here (those are per scenario: WarmUp does it on the worker).
"""
from __future__ import annotations

from ..campaigns import campaign  # noqa: F401 - imported here, once
from ..running import engine
from ..scenario import registry

registry.discover(studies=True)
engine._load()
