"""Contracts shared by the orchestrator, the compiled stepping engine and the
in-process Python units (pymunk mechanism, sensor models, mock units).

Semantics of one base tick k (time t_k = k / base_rate, exact: rates are
``fractions.Fraction`` Hz and every unit steps every ``period_ticks`` ticks):

1. players due at k write their table row ``k // period`` into their slots
   (zero-order hold; past the end of the table the last row is held);
2. for every unit due at k, in execution order (topological over direct
   feedthrough): set its inputs from the signal slots (``gain*slot+offset``),
   then get its outputs into their slots, so a feedthrough output already
   reflects the inputs set at t_k;
3. recorders due at k copy their slots into the next row of their buffer;
4. every unit due at k advances from t_k to t_k + h (``doStep``);
5. one-step-delay connections copy their source slot into their delay slot.

A Python unit implements :class:`PythonUnit`; the engine calls ``exchange``
in phase 2 and ``do_step`` in phase 4. It reads and writes the shared signal
array through the slot indices it was bound to. Values are SI.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class PortInfo:
    """One port of a unit: SI unit string, description and start value."""

    name: str
    unit: str = "1"
    description: str = ""
    start: float = 0.0


@runtime_checkable
class PythonUnit(Protocol):
    """An in-process unit with the same port protocol as an FMU."""

    inputs: dict[str, PortInfo]
    outputs: dict[str, PortInfo]
    parameters: dict[str, PortInfo]
    #: output name -> names of the inputs it depends on directly
    feedthrough: dict[str, set[str]]

    def setup(self, parameters: dict[str, float], seed: int) -> None:
        """Apply parameters and the scenario-derived seed; build the model."""

    def reset(self) -> None:
        """Return to the state right after ``setup`` (bit-identical reruns)."""

    def bind(self, signals: np.ndarray, input_slots: dict[str, int],
             output_slots: dict[str, int]) -> None:
        """Attach to the shared float64 signal array."""

    def exchange(self, t: float) -> None:
        """Read inputs from the signal array, write outputs at time t (s)."""

    def do_step(self, t: float, h: float) -> None:
        """Advance from t to t + h, s. Raise UnitError on failure."""


class UnitError(RuntimeError):
    """A unit failed: names the unit, the time, the status and its log."""

    def __init__(self, unit: str, time: float, status: str, log: list[str] | None = None,
                 call: str = ""):
        self.unit, self.time, self.status, self.call = unit, time, status, call
        self.log = list(log or [])
        tail = "\n".join("    " + line for line in self.log[-10:])
        msg = f"unit '{unit}' failed at t={time:.6g} s: {call} returned {status}"
        super().__init__(msg + (f"\n  its log:\n{tail}" if tail else ""))


@dataclass
class FmuBinding:
    """What the engine needs to call one instantiated, initialized FMU."""

    fmi_version: int          # 2 or 3
    instance: int             # fmi2Component / fmi3Instance pointer value
    set_real: int             # address of fmi2SetReal / fmi3SetFloat64
    get_real: int             # address of fmi2GetReal / fmi3GetFloat64
    do_step: int              # address of fmi2DoStep / fmi3DoStep


@dataclass
class UnitOps:
    """One unit in the compiled program."""

    name: str
    period_ticks: int
    step_size: float                      # h in s (exact period / rate)
    binding: FmuBinding | None = None     # FMU unit
    python: PythonUnit | None = None      # or a Python unit
    in_vrs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    in_src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    in_gain: np.ndarray = field(default_factory=lambda: np.zeros(0))
    in_offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    out_vrs: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    out_dst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: the unit's captured log lines (FMU logger callback), quoted in UnitError
    log_lines: list[str] = field(default_factory=list)


@dataclass
class PlayerOps:
    """A signal source: table rows played at its period into slots."""

    name: str
    period_ticks: int
    table: np.ndarray          # (n_rows, n_cols) float64, C-contiguous
    dst: np.ndarray            # (n_cols,) int64 slots


@dataclass
class RecorderOps:
    """Records slots every period into ``buffer`` (n_samples, n_cols)."""

    name: str
    period_ticks: int
    src: np.ndarray            # (n_cols,) int64 slots
    buffer: np.ndarray         # preallocated float64, C-contiguous


@dataclass
class DelayOps:
    """One-step delay: after phase 4 of a tick where the consumer is due,
    copy ``src`` slot into ``dst`` slot (the consumer reads ``dst``)."""

    period_ticks: int
    src: int
    dst: int


@dataclass
class Program:
    base_rate: object                      # fractions.Fraction, Hz
    n_ticks: int
    signals: np.ndarray                    # float64 slots, initial values set
    units: list[UnitOps]                   # in execution order
    players: list[PlayerOps] = field(default_factory=list)
    recorders: list[RecorderOps] = field(default_factory=list)
    delays: list[DelayOps] = field(default_factory=list)
