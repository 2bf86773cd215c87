"""Contracts between the units and everything that runs them: a port
(:class:`PortInfo`), an in-process unit (:class:`PythonUnit`), a unit's
failure (:class:`UnitError`) and what the compiled engine needs to call an
instantiated FMU (:class:`FmuBinding`). The per-tick semantics the engine
runs these under are in :mod:`orchestrator.planning.program`. Values are SI.
"""
from __future__ import annotations

from dataclasses import dataclass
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

    def __reduce__(self):
        # rebuilt from its fields (a Dask worker sends it to the parent pickled; the
        # default calls UnitError(message), which lacks time and status)
        return (type(self), (self.unit, self.time, self.status, self.log, self.call),
                self.__dict__)


@dataclass
class FmuBinding:
    """What the engine needs to call one instantiated, initialized FMU."""

    fmi_version: int          # 2 or 3
    instance: int             # fmi2Component / fmi3Instance pointer value
    set_real: int             # address of fmi2SetReal / fmi3SetFloat64
    get_real: int             # address of fmi2GetReal / fmi3GetFloat64
    do_step: int              # address of fmi2DoStep / fmi3DoStep
    #: the worst status a call through this binding returned: 3 Error, 4 Fatal,
    #: 0 none. FMI 2.0 sec. 2.1.3 / FMI 3.0 sec. 2.2.4: after Fatal no further
    #: call; after Error only reset and free. The engine sets it, the unit obeys it.
    failed: int = 0
