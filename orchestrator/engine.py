"""The stepping engine: runs a compiled :class:`~orchestrator.protocol.Program`.

Python builds and owns the schedule (:class:`~orchestrator.protocol.Program`);
:class:`Engine` executes its ticks. The tick semantics are those of the
:mod:`orchestrator.protocol` docstring; :mod:`orchestrator.engine_reference`
is the plain-Python oracle they are tested against.

The orchestrator owns the FMU instances (instantiation, initialization,
snapshots, reset); the engine only calls ``SetReal/GetReal/DoStep`` through
the function addresses of :class:`~orchestrator.protocol.FmuBinding`, which
:func:`binding_from_slave` takes from an fmpy slave.
"""
from __future__ import annotations

import ctypes

from .engine_reference import ReferenceEngine
from .protocol import FmuBinding, Program

__all__ = ["Engine", "binding_from_slave"]


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def binding_from_slave(slave) -> FmuBinding:
    """The FMI function addresses and instance pointer of an fmpy slave.

    Parameters
    ----------
    slave : fmpy.fmi2.FMU2Slave or fmpy.fmi3.FMU3Slave
        Instantiated (and normally initialized) co-simulation slave. It must
        outlive the engine: the engine holds raw pointers into it.

    Returns
    -------
    FmuBinding
        ``fmi2SetReal/fmi2GetReal/fmi2DoStep`` or
        ``fmi3SetFloat64/fmi3GetFloat64/fmi3DoStep`` addresses and the
        ``fmi2Component``/``fmi3Instance`` pointer.
    """
    dll = getattr(slave, "dll", None)
    if dll is None:
        raise TypeError(f"{type(slave).__name__} has no loaded shared library (.dll); "
                        f"expected an fmpy FMU2Slave or FMU3Slave")
    # fmpy 0.3.32 calls the FMI 3 instance `component` too; accept `instance`
    inst = getattr(slave, "component", None) or getattr(slave, "instance", None)
    inst = getattr(inst, "value", inst)
    if not inst:
        raise ValueError(f"{type(slave).__name__} is not instantiated (component is NULL); "
                         f"call instantiate() first")
    if hasattr(dll, "fmi3DoStep"):
        return FmuBinding(3, int(inst), _address(dll.fmi3SetFloat64),
                          _address(dll.fmi3GetFloat64), _address(dll.fmi3DoStep))
    if hasattr(dll, "fmi2DoStep"):
        return FmuBinding(2, int(inst), _address(dll.fmi2SetReal), _address(dll.fmi2GetReal),
                          _address(dll.fmi2DoStep))
    raise ValueError(f"{type(slave).__name__}: library exports neither fmi2DoStep nor "
                     f"fmi3DoStep (not a co-simulation FMU?)")


class Engine(ReferenceEngine):
    """Executes a program's ticks.

    Parameters
    ----------
    program : Program
        The schedule. Arrays (signals, player tables, recorder buffers) are
        used in place, not copied.

    Notes
    -----
    Provisional: delegates to :class:`~orchestrator.engine_reference.ReferenceEngine`
    until the compiled loop lands; the API below is the stable one.

    ``run(start_tick, stop_tick)`` executes ticks ``[start_tick, stop_tick)``;
    chunks must be contiguous from 0. It raises
    :class:`~orchestrator.protocol.UnitError` when an FMI call returns
    Discard/Error/Fatal (Warning is fine) or a Python unit raises; rows
    recorded before the failure are kept. ``rows_recorded(i)`` counts the rows
    written into recorder ``i``; ``reset_counters()`` starts a new trial
    (rows and tick to 0, signals back to their values at construction).
    """
