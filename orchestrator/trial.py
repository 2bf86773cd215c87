"""One trial: reset the units, set the command tables, run the engine in
chunks, return the recorded signals as numpy arrays.

A unit failure (an FMI status Discard/Error/Fatal, a Python unit raising)
ends the trial with ``status="failed"`` and the :class:`~orchestrator.protocol.UnitError`
(unit, time, status, the unit's log); the rows recorded up to the failure are
kept. Ctrl-C (KeyboardInterrupt) is not swallowed: it propagates after the
engine has stopped between two chunks or inside one, and the campaign keeps
every trial finished before.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .protocol import UnitError

#: ticks per engine call: small enough for a live progress bar and a prompt
#: Ctrl-C, large enough that the Python overhead per chunk is negligible
CHUNK_S = 0.25


@dataclass
class TrialResult:
    """The recorded signals of one trial.

    Attributes
    ----------
    index : int
        Trial number in its campaign (0-based).
    time : dict of str to ndarray
        Recorder name -> sample times, s (exact ``k * period / base``).
    signals : dict of str to ndarray
        Signal name (``joint.theta``) -> (n_samples,) or, for a replicated
        unit or source, (n_samples, n_members) array, SI.
    recorder_of : dict of str to str
        Signal name -> recorder name (its time base).
    members : dict of str to list of str
        Replicated signal -> member names of its columns.
    units : dict of str to str
        Signal name -> SI unit.
    tables : dict of str to ndarray
        Source tables played in this trial.
    status : str
        "ok" or "failed".
    error : UnitError or None
        The failure, if any.
    t_end : float
        Simulated time reached, s.
    """

    index: int
    time: dict[str, np.ndarray]
    signals: dict[str, np.ndarray]
    recorder_of: dict[str, str]
    members: dict[str, list[str]]
    units: dict[str, str]
    tables: dict[str, np.ndarray]
    status: str = "ok"
    error: UnitError | None = None
    t_end: float = 0.0
    extra: dict = field(default_factory=dict)

    def time_of(self, signal: str) -> np.ndarray:
        """Sample times, s, of a signal."""
        return self.time[self.recorder_of[signal]]

    def column(self, signal: str, member: str) -> np.ndarray:
        """One member's column of a replicated signal."""
        return self.signals[signal][:, self.members[signal].index(member)]


def run_trial(system, index: int = 0, tables: dict | None = None, progress=None) -> TrialResult:
    """Run one trial of ``system``.

    Parameters
    ----------
    system : orchestrator.system.System
        Built system (its units are reset first).
    index : int
        Trial number (passed to units' ``set_trial``).
    tables : dict of str to ndarray, optional
        Source tables for this trial (rows at the source's rate); others keep
        their current table.
    progress : callable, optional
        ``progress(fraction_done)`` after each chunk.

    Returns
    -------
    TrialResult
    """
    system.reset(index)
    for name, table in (tables or {}).items():
        system.set_table(name, table)
    eng, n = system.engine, system.n_ticks
    chunk = max(1, int(Fraction(CHUNK_S) * system.base_rate))
    error, k = None, 0
    try:
        while k < n:
            stop = min(n, k + chunk)
            eng.run(k, stop)
            k = stop
            if progress is not None:
                progress(k / n)
        system.finish()          # the last step of out-of-process units reports here
    except UnitError as e:
        error = e
    return collect(system, index, error, k)


def collect(system, index: int, error: UnitError | None, ticks_done: int) -> TrialResult:
    """Copy the recorded rows out of the engine buffers into a TrialResult."""
    base = system.base_rate
    num, den = base.numerator, base.denominator
    time, signals, rec_of, members, units = {}, {}, {}, {}, {}
    for ri, (name, rops) in enumerate(zip(system.recorder_names, system.program.recorders)):
        rows = system.engine.rows_recorded(ri)
        time[name] = np.arange(rows, dtype=float) * float(rops.period_ticks * den) / num
    for sig, lay in system.layout.items():
        rname = system.recorder_names[lay.recorder]
        rows = system.engine.rows_recorded(lay.recorder)
        data = system.program.recorders[lay.recorder].buffer[:rows, lay.cols]
        if np.any(lay.scale != 1.0) or np.any(lay.offset != 0.0):
            data = data * lay.scale + lay.offset
        else:
            data = data.copy()
        signals[sig] = data if lay.members is not None else data[:, 0]
        rec_of[sig] = rname
        units[sig] = lay.unit
        if lay.members is not None:
            members[sig] = list(lay.members)
    t_end = float(Fraction(ticks_done) / base)
    if error is not None:
        t_end = error.time
    return TrialResult(index, time, signals, rec_of, members, units,
                       {k: v.copy() for k, v in system.tables.items()},
                       "failed" if error is not None else "ok", error, t_end)
