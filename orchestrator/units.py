"""Units: what a unit offers (:class:`UnitInterface`, read without running
it) and the runtime units: :class:`FmuUnit` (an FMI 2.0/3.0 co-simulation FMU
through fmpy) and in-process Python units (:class:`orchestrator.protocol.PythonUnit`).

FMU life cycle (every status checked; a failure raises
:class:`~orchestrator.protocol.UnitError` with the FMU's own log lines)::

    instantiate (logger callback -> log_lines) -> setupExperiment ->
    set parameters and start values -> enter/exit initialization ->
    snapshot (getFMUstate when canGetAndSetFMUstate)

Reset between trials restores the snapshot; without state support the unit is
reset (``fmi2Reset``/``fmi3Reset``) and initialized again; when even that
fails it is freed and instantiated again (its :class:`FmuBinding` changes,
which :meth:`FmuUnit.reset` reports by returning True).
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

from .protocol import FmuBinding, PortInfo, UnitError

#: lines of an FMU log kept between resets (older ones are dropped: long campaigns
#: must not grow memory; the lines of the failing trial are the ones that matter)
LOG_KEEP = 500


@dataclass
class PortSpec:
    """One variable of a unit as the scenario sees it."""

    name: str
    causality: str               # "input", "output", "parameter"
    unit: str = "1"
    start: float | None = None
    type: str = "Real"           # Real/Float64 only can be connected
    variability: str = "continuous"
    description: str = ""
    vr: int | None = None        # FMU value reference
    #: SI value = scale * fmu value + offset (vendor port maps)
    scale: float = 1.0
    offset: float = 0.0


@dataclass
class UnitInterface:
    """Ports, parameters and feedthrough of a unit."""

    inputs: dict[str, PortSpec]
    outputs: dict[str, PortSpec]
    parameters: dict[str, PortSpec]
    feedthrough: dict[str, set[str]]          # output -> inputs it depends on directly
    kind: str = "python"                      # "fmu" or "python"
    fmi_version: int | None = None
    path: Path | None = None
    can_get_set_state: bool = False
    model_identifier: str = ""
    #: for python units: a factory building a fresh instance
    factory: object = None
    #: FMU inputs/outputs that are not Real/Float64 (not connectable; keep their start)
    non_real: dict[str, PortSpec] = field(default_factory=dict)

    def port(self, name: str) -> PortSpec | None:
        return self.inputs.get(name) or self.outputs.get(name) or self.parameters.get(name)


_SI_REAL = {"Real", "Float64", "Float32"}


def fmu_interface(path: Path) -> UnitInterface:
    """Read an FMU's interface from its modelDescription.xml."""
    import fmpy
    try:
        md = fmpy.read_model_description(str(path))
    except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions
        raise ValueError(f"{path}: cannot read the FMU: {e}") from None
    if md.coSimulation is None:
        raise ValueError(f"{path}: not a co-simulation FMU (model exchange only: "
                         f"use kind: model_exchange)")
    version = int(str(md.fmiVersion).split(".")[0])
    ins, outs, pars, non_real = {}, {}, {}, {}
    by_name = {}
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None
                          and getattr(v.declaredType, "unit", None) else None) or "1"
        start = None
        if v.start is not None:
            try:
                start = float(v.start)
            except (TypeError, ValueError):
                start = None
        ps = PortSpec(v.name, v.causality, unit, start, v.type, v.variability or "",
                      v.description or "", v.valueReference)
        by_name[v.name] = ps
        if v.causality in ("input", "output") and v.type not in _SI_REAL:
            non_real[v.name] = ps
        elif v.causality == "input":
            ins[v.name] = ps
        elif v.causality == "output":
            outs[v.name] = ps
        elif v.causality == "parameter":
            pars[v.name] = ps
    ft = {}
    listed = {u.variable.name: u for u in md.outputs}
    for name in outs:
        u = listed.get(name)
        if u is None or u.dependencies is None:
            ft[name] = set(ins)        # the standard's conservative default: all inputs
        else:
            ft[name] = {d.name for d in u.dependencies if d.name in ins}
    return UnitInterface(ins, outs, pars, ft, "fmu", version, Path(path),
                         bool(md.coSimulation.canGetAndSetFMUstate),
                         md.coSimulation.modelIdentifier, non_real=non_real)


def load_factory(spec: str):
    """``"package.module:Class"`` -> the class (or function)."""
    mod, _, attr = spec.partition(":")
    module = importlib.import_module(mod)
    try:
        return getattr(module, attr)
    except AttributeError:
        names = [n for n in dir(module) if not n.startswith("_")]
        import difflib
        m = difflib.get_close_matches(attr, names, n=1)
        raise AttributeError(f"module '{mod}' has no '{attr}'"
                             + (f"; did you mean '{m[0]}'?" if m else "")) from None


def python_interface(unit) -> UnitInterface:
    """Interface of an in-process :class:`~orchestrator.protocol.PythonUnit` instance."""
    def conv(d: dict[str, PortInfo], causality):
        return {n: PortSpec(n, causality, p.unit or "1", p.start, "Real", "continuous",
                            p.description) for n, p in d.items()}
    ins = conv(unit.inputs, "input")
    outs = conv(unit.outputs, "output")
    ft = {o: set(unit.feedthrough.get(o, set())) for o in outs}
    return UnitInterface(ins, outs, conv(unit.parameters, "parameter"), ft, "python")


# -----------------------------------------------------------------------------------------
# FMU runtime

_extract_lock = threading.Lock()
_extracted: dict[str, str] = {}


def extracted_dir(path: Path) -> str:
    """Unzip an FMU once per process (keyed by content hash); reused by all instances."""
    import fmpy
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    with _extract_lock:
        d = _extracted.get(digest)
        if d is None or not os.path.isdir(d):
            d = tempfile.mkdtemp(prefix=f"cosim_{Path(path).stem}_{digest}_")
            fmpy.extract(str(path), d)
            _extracted[digest] = d
    return d


def cleanup_extracted() -> None:
    with _extract_lock:
        for d in _extracted.values():
            shutil.rmtree(d, ignore_errors=True)
        _extracted.clear()


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class FmuUnit:
    """One instance of a co-simulation FMU, initialized and ready to step.

    Parameters
    ----------
    name : str
        Instance name (``joint[l_elbow_bend]``), used in errors.
    path : Path
        The .fmu archive.
    interface : UnitInterface
        From :func:`fmu_interface`.
    values : dict of str to float
        Parameter and input start values to set before initialization, in
        the FMU's own units (already converted from SI by the caller).
    step_size : float
        Communication step, s.
    """

    def __init__(self, name: str, path: Path, interface: UnitInterface,
                 values: dict[str, float], step_size: float):
        self.name, self.path, self.interface = name, Path(path), interface
        self.values = dict(values)
        self.step_size = step_size
        self.log_lines: list[str] = []
        self.slave = None
        self._state = None
        self.resets = 0
        self.reinstantiations = 0
        self._instantiate()
        self._initialize()
        self._snapshot()

    # -- life cycle --------------------------------------------------------------
    def _call(self, what: str, fn, *args, **kwargs):
        from fmpy.fmi1 import FMICallException
        t = 0.0
        try:
            return fn(*args, **kwargs)
        except FMICallException as e:
            status = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"][e.status] \
                if 0 <= e.status < 6 else str(e.status)
            raise UnitError(self.name, t, status, self.log_lines, call=e.function or what) from None
        except UnitError:
            raise
        except Exception as e:  # noqa: BLE001 - fmpy raises plain Exceptions (instantiate)
            raise UnitError(self.name, t, "Error", self.log_lines + [str(e)], call=what) from None

    def _instantiate(self):
        from fmpy import read_model_description
        md = read_model_description(str(self.path))
        unzip = extracted_dir(self.path)
        iface = self.interface
        kwargs = dict(guid=md.guid, modelIdentifier=iface.model_identifier,
                      unzipDirectory=unzip, instanceName=self.name)
        lines = self.log_lines
        if iface.fmi_version == 2:
            from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE,
                                   fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                                   fmi2CallbackLoggerTYPE, free)
            from fmpy.logging import addLoggerProxy

            def logger(env, instance, status, category, message):
                _append(lines, status, category, message)

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(logger)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            addLoggerProxy(ctypes.byref(cb))
            self._callbacks = (cb, logger)
            self.slave = self._call("instantiate", FMU2Slave, **kwargs)
            self._call("fmi2Instantiate", self.slave.instantiate, False, cb, True)
        else:
            from fmpy.fmi3 import FMU3Slave

            def logger(env, status, category, message):
                _append(lines, status, category, message)

            self._callbacks = (logger,)
            self.slave = self._call("instantiate", FMU3Slave, **kwargs)
            self._call("fmi3InstantiateCoSimulation", self.slave.instantiate, False, True,
                       False, False, logger)

    def _set_values(self):
        if not self.values:
            return
        vrs = [self.interface.port(n).vr for n in self.values]
        vals = [float(v) for v in self.values.values()]
        if self.interface.fmi_version == 2:
            self._call("fmi2SetReal", self.slave.setReal, vrs, vals)
        else:
            self._call("fmi3SetFloat64", self.slave.setFloat64, vrs, vals)

    def _initialize(self):
        s = self.slave
        if self.interface.fmi_version == 2:
            self._call("fmi2SetupExperiment", s.setupExperiment, None, 0.0)
            self._set_values()
            self._call("fmi2EnterInitializationMode", s.enterInitializationMode)
            self._call("fmi2ExitInitializationMode", s.exitInitializationMode)
        else:
            self._set_values()
            self._call("fmi3EnterInitializationMode", s.enterInitializationMode, None, 0.0)
            self._call("fmi3ExitInitializationMode", s.exitInitializationMode)

    def _snapshot(self):
        self._state = None
        if self.interface.can_get_set_state:
            get = self.slave.getFMUstate if self.interface.fmi_version == 2 else \
                self.slave.getFMUState
            self._state = self._call("getFMUstate", get)

    def binding(self) -> FmuBinding:
        from .engine import binding_from_slave
        return binding_from_slave(self.slave)

    def reset(self) -> bool:
        """Back to the state right after initialization.

        Returns
        -------
        bool
            True if the instance was re-created (the engine must be re-bound).
        """
        self.resets += 1
        if len(self.log_lines) > LOG_KEEP:
            del self.log_lines[:-LOG_KEEP]
        s = self.slave
        if self._state is not None:
            set_ = s.setFMUstate if self.interface.fmi_version == 2 else s.setFMUState
            self._call("setFMUstate", set_, self._state)
            return False
        try:
            self._call("reset", s.reset)
            self._initialize()
            return False
        except UnitError:
            self.close()
            self.reinstantiations += 1
            self._instantiate()
            self._initialize()
            return True

    def close(self):
        s, self.slave = self.slave, None
        if s is None:
            return
        try:
            if self._state is not None:
                (s.freeFMUstate if self.interface.fmi_version == 2 else s.freeFMUState)(self._state)
            self._state = None
            s.terminate()
        except Exception:  # noqa: BLE001 - closing after an error: free regardless
            pass
        try:
            s.freeInstance()
        except Exception:  # noqa: BLE001
            pass

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass


def _append(lines: list, status, category, message):
    label = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
    st = label[status] if isinstance(status, int) and 0 <= status < 6 else str(status)
    dec = (lambda b: b.decode("utf-8", "replace") if isinstance(b, bytes) else str(b))
    lines.append(f"[{st}] {dec(category)}: {dec(message)}")
