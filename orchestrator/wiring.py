"""The wiring of a scenario against its units' real interfaces.

Expands replicated units (``joint`` over set ``joints`` -> ``joint[l_elbow]``,
...), resolves every connection endpoint to an instance port, checks
causality, types, units, writers and unconnected inputs, and computes the
execution order within a tick.

Execution order (see :mod:`orchestrator.protocol` for the tick semantics):
a unit exchanges (sets inputs, gets outputs) all its ports at once, so a
zero-delay connection ``A.y -> B.u`` where ``u`` feeds through to an output
of ``B`` forces A before B ("hard" edge); a cycle of hard edges is an
algebraic loop and is reported with its units. Every other zero-delay
connection is "soft": it is honoured (producer first, so the consumer reads
the value of this tick) unless it would close a cycle; then the consumer
reads the producer's value of its previous exchange. That stale read, a
one-step delay (``delay: 1``) and the hold between rates are the latency
boundaries :func:`loop_report` prints for every feedback loop.

Inputs: every input must be driven, by a connection or by a constant under
the unit's ``inputs:``. An input silently left at its start value is a
classic co-simulation bug, so there are no optional inputs.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from fractions import Fraction

from .scenario import ConnectionSpec, Endpoint, Scenario, UnitSpec
from .schedule import RateError, base_rate, n_samples, n_ticks, period_ticks
from .spec import Problems, closest, valid_list
from .units import PortSpec, UnitInterface


@dataclass
class Instance:
    name: str                   # "joint[l_elbow]" or "valve"
    unit: str                   # the scenario unit name
    member: str | None
    index: int | None           # member index in its set
    spec: UnitSpec
    iface: UnitInterface
    position: int = 0           # scenario order (ties in the sort)


@dataclass
class Link:
    """One resolved connection into one instance input."""

    dst: str                    # instance
    dst_port: str
    src_kind: str               # "unit" or "source"
    src: str                    # instance or source name
    src_port: str
    src_col: int                # column of the source table (sources), else -1
    gain: float
    offset: float
    delay: int
    conn: ConnectionSpec | None


@dataclass
class SourceLayout:
    name: str
    columns: list[tuple[str, str | None]]   # (port, member) per table column
    period: int
    n_rows: int                             # rows needed for one trial


@dataclass
class RecordedSignal:
    name: str                   # "joint.theta" (all members) or "joint[m].theta"
    columns: list[tuple[str, str, str, int]]   # (kind, instance/source, port, src col)
    members: list[str] | None
    unit: str = "1"


@dataclass
class Loop:
    units: list[str]            # scenario units around the loop
    boundaries: int
    latency_s: float
    detail: list[str]


@dataclass
class Wiring:
    base_rate: Fraction
    n_ticks: int
    interfaces: dict[str, UnitInterface]
    instances: dict[str, Instance]          # in execution order
    order: list[str]
    periods: dict[str, int]
    links: list[Link]
    constants: dict[tuple[str, str], float]
    sources: dict[str, SourceLayout]
    recorders: dict[str, list[RecordedSignal]]
    recorder_periods: dict[str, int]
    loops: list[Loop] = field(default_factory=list)
    stale: list[Link] = field(default_factory=list)


def describe_unit(spec: UnitSpec) -> UnitInterface:
    """The interface of a scenario unit (builds built-in FMUs on demand)."""
    from .units import fmu_interface, load_factory, python_interface
    if spec.kind == "model_exchange" or spec.isolate:
        unit = vendor_unit(spec, instance_name=spec.name)
        return python_interface(unit)
    if spec.python is not None:
        factory = load_factory(spec.python)
        iface = python_interface(factory(**spec.settings))
        iface.factory = factory
        return iface
    path = fmu_path(spec)
    iface = fmu_interface(path)
    if spec.port_map:
        iface = apply_port_map(iface, spec)
    return iface


def fmu_path(spec: UnitSpec):
    if spec.fmu is not None:
        return spec.fmu
    from fmus.build import builtin_fmu
    return builtin_fmu(spec.builtin, spec.fmi_version)


def apply_port_map(iface: UnitInterface, spec: UnitSpec) -> UnitInterface:
    """:func:`port_map_interface` of a scenario unit's FMU under its ``port_map``."""
    return port_map_interface(iface, spec.port_map,
                              f"{spec.port_map_loc} units.{spec.name}.port_map")


def port_map_interface(iface: UnitInterface, port_map, where: str) -> UnitInterface:
    """The interface of a co-simulation FMU under a vendor port map, for
    :class:`~orchestrator.units.FmuUnit` (compiled engine or a Python host).

    The mapped ports are those :func:`orchestrator.vendor.fmu_file.resolve_ports`
    gives (the view the vendor checks and the model-exchange and
    out-of-process units use): outputs may be FMU locals, port-map
    parameters are in SI. Each port carries the map's affine conversion
    from the FMU value, ``si = scale * fmu + offset`` (``PortMapping.affine``
    of the FMU's declared unit: mm -> m is 1e-3, deg -> rad is pi/180), and is
    labelled with the SI unit it produces (``PortMapping.port_unit``).
    With a port map, the mapped ports are the unit's ports: an unmapped FMU
    input keeps its start value (as on the model-exchange and out-of-process
    paths, :mod:`orchestrator.vendor.fmu_file`).

    On the compiled path the engine's signal slots hold FMU values; the
    conversion is applied where a value crosses into SI: folded into the
    gain/offset of every connection reading or writing the port
    (:func:`_resolve_connection`), into every recorder of an output
    (:class:`orchestrator.system.SignalLayout`), and into parameters and
    constant inputs before they are set.

    Parameters
    ----------
    iface : UnitInterface
        From :func:`orchestrator.units.fmu_interface`.
    port_map : dict
        Raw scenario node or parsed :class:`~orchestrator.vendor.port_map.PortMapping` s.
    where : str
        Location for messages (``"s.yaml:14 units.plant.port_map"``).

    Returns
    -------
    UnitInterface
        Ports in scenario names with ``scale``/``offset`` (SI per FMU unit).
    """
    try:
        from .vendor.fmu_file import read_description, resolve_ports, variables
        from .vendor.port_map import as_port_map
    except ImportError:
        raise ValueError("port_map: needs orchestrator.vendor.port_map, not available yet") from None
    mapping = as_port_map(port_map, where)
    md = read_description(iface.path)
    layout = resolve_ports(md, mapping, where=f"{where}.")
    out = UnitInterface({}, {}, {}, {}, iface.kind, iface.fmi_version, iface.path,
                        iface.can_get_set_state, iface.model_identifier)
    out.non_real = {}         # unmapped non-real ports are not ports under a map

    def spec_of(rp, causality: str) -> PortSpec:
        v = rp.variable
        return PortSpec(rp.port, causality, rp.info.unit, _raw_start(v), v.type,
                        v.variability or "", v.description or "", v.valueReference,
                        scale=rp.gain, offset=rp.offset)

    for port, rp in layout.inputs.items():
        out.inputs[port] = spec_of(rp, "input")
    for port, rp in layout.outputs.items():
        out.outputs[port] = spec_of(rp, "output")
    # feedthrough in port names: the FMU's declared dependencies (FMU names) through
    # the map; an output mapped onto a local has none if it is a state, else all inputs
    out.feedthrough = {o: set(deps) for o, deps in layout.feedthrough.items()}
    byname = variables(md)
    pports = layout.parameter_ports or {}
    for name, info in layout.parameters.items():
        if name in pports:
            out.parameters[name] = spec_of(pports[name], "parameter")
        else:
            ps = iface.parameters.get(name)
            v = byname[name]
            out.parameters[name] = ps if ps is not None else PortSpec(
                name, "parameter", info.unit, _raw_start(v), v.type, v.variability or "",
                v.description or "", v.valueReference)
    return out


def _raw_start(v) -> float | None:
    """An FMU variable's start value as a float, in the FMU's own unit."""
    try:
        return float(v.start) if v.start not in (None, "") else None
    except (TypeError, ValueError):
        return None


def vendor_unit(spec: UnitSpec, instance_name: str, parameters: dict | None = None,
                log_dir=None):
    """A model-exchange or out-of-process unit from orchestrator.vendor.

    ``isolate: true`` gives an :class:`~orchestrator.vendor.isolated.IsolatedFmuUnit`
    (``kind: model_exchange`` -> ``"ME"``; otherwise co-simulation if the FMU
    has it), whose worker
    log goes to ``log_dir`` (the run directory's ``logs/``; a temporary
    folder when None). Parameters are FMU variable names in the FMU's own
    units, or port-map names in SI.
    """
    path = fmu_path(spec)
    where = f"{spec.port_map_loc} units.{spec.name}.port_map"
    pmap = spec.port_map
    if pmap:
        from .vendor.port_map import as_port_map
        pmap = as_port_map(pmap, where)
    if spec.isolate:
        try:
            from .vendor.isolated import STARTUP_TIMEOUT_S, IsolatedFmuUnit
        except ImportError:
            raise ValueError("isolate: true needs orchestrator.vendor.isolated, not available "
                             "yet") from None
        return IsolatedFmuUnit(path, spec.rate, parameters or {}, pmap or None,
                               timeout_s=spec.timeout_s or 10.0,
                               startup_timeout_s=spec.startup_timeout_s or STARTUP_TIMEOUT_S,
                               name=instance_name,
                               kind="ME" if spec.kind == "model_exchange" else None,
                               log_dir=log_dir)
    try:
        from .vendor.model_exchange import ModelExchangeUnit
    except ImportError:
        raise ValueError("kind: model_exchange needs orchestrator.vendor.model_exchange, "
                         "not available yet") from None
    return ModelExchangeUnit(path, spec.rate, parameters or {}, pmap or None, name=instance_name)


def _unit_key(scen: Scenario, unit: str) -> str:
    return f"units.{unit}"


def check_wiring(scen: Scenario, probs: Problems) -> Wiring | None:
    """Resolve and check the wiring; problems go to ``probs``; sets ``scen.wiring``."""
    ifaces: dict[str, UnitInterface] = {}
    # units other than vendor FMU files first: their port units are what the
    # vendor checks compare the vendor FMU's ports with
    vendor = {n for n, s in scen.units.items() if s.fmu is not None and s.fmu.is_file()}
    for name, spec in scen.units.items():
        if name in vendor:
            continue
        try:
            ifaces[name] = describe_unit(spec)
        except Exception as e:  # noqa: BLE001 - any failure to load a unit is a scenario problem
            probs.add(spec.loc.line, _unit_key(scen, name), f"cannot load {spec.source_text}: "
                      f"{type(e).__name__}: {e}")
    vendor_failed = _vendor_checks(scen, probs, ifaces)
    for name, spec in scen.units.items():
        if name not in vendor or name in vendor_failed:
            continue
        try:
            ifaces[name] = describe_unit(spec)
        except Exception as e:  # noqa: BLE001 - any failure to load a unit is a scenario problem
            probs.add(spec.loc.line, _unit_key(scen, name), f"cannot load {spec.source_text}: "
                      f"{type(e).__name__}: {e}")
    if len(ifaces) != len(scen.units):
        return None

    # timing
    try:
        rates = [u.rate for u in scen.units.values()] + [s.rate for s in scen.sources.values()] \
            + [r.rate for r in scen.record.values()]
        base = base_rate(rates)
        nt = n_ticks(scen.duration_s, base)
    except RateError as e:
        probs.add(scen.duration_line, "duration_s", str(e))
        return None

    # instances
    insts: dict[str, Instance] = {}
    for pos, (name, spec) in enumerate(scen.units.items()):
        members = scen.members(spec.for_each)
        if members is None:
            insts[name] = Instance(name, name, None, None, spec, ifaces[name], pos)
        else:
            for i, m in enumerate(members):
                n = f"{name}[{m}]"
                insts[n] = Instance(n, name, m, i, spec, ifaces[name], pos)

    # parameters and constant inputs
    consts: dict[tuple[str, str], float] = {}
    for name, spec in scen.units.items():
        iface = ifaces[name]
        for p, pv in spec.parameters.items():
            if p not in iface.parameters:
                where = ("an input: give it under inputs:" if p in iface.inputs else
                         "an output" if p in iface.outputs else "not a parameter")
                probs.add(pv.loc.line, f"units.{name}.parameters.{p}",
                          f"'{p}' is {where} of {spec.source_text} (parameters: "
                          f"{valid_list(iface.parameters)}){closest(p, iface.parameters)}")
        for p, pv in spec.inputs.items():
            if p not in iface.inputs:
                probs.add(pv.loc.line, f"units.{name}.inputs.{p}",
                          f"'{p}' is not an input of {spec.source_text} (inputs: "
                          f"{valid_list(iface.inputs)}){closest(p, iface.inputs)}")
                continue
            table = scen.sets[spec.for_each].table if spec.for_each else None
            for inst in (i for i in insts.values() if i.unit == name):
                consts[(inst.name, p)] = pv.resolve(table, inst.index)

    # sources
    layouts: dict[str, SourceLayout] = {}
    for sname, src in scen.sources.items():
        members = scen.members(src.for_each)
        cols = [(p, m) for p in src.ports for m in (members or [None])]
        per = period_ticks(src.rate, base)
        need = n_samples(nt, per)
        layouts[sname] = SourceLayout(sname, cols, per, need)
        for port, arr in (src.data or {}).items():
            if arr.shape[0] < need:
                probs.add(src.loc.line, f"sources.{sname}",
                          f"port '{port}' has {arr.shape[0]} rows at {src.rate} Hz = "
                          f"{arr.shape[0] / float(src.rate):g} s; the trial needs {need} rows "
                          f"({float(scen.duration_s):g} s)")

    # connections
    links: list[Link] = []
    for c in scen.connections:
        links.extend(_resolve_connection(scen, c, insts, ifaces, layouts, probs))

    # writers, unconnected inputs, units
    drivers: dict[tuple[str, str], list[str]] = {}
    for ln in links:
        drivers.setdefault((ln.dst, ln.dst_port), []).append(f"{ln.conn.key} (line {ln.conn.loc.line})")
    for (inst, port) in consts:
        drivers.setdefault((inst, port), []).append(
            f"units.{insts[inst].unit}.inputs.{port} (line {insts[inst].spec.inputs[port].loc.line})")
    reported = set()
    for (inst, port), ds in drivers.items():
        if len(ds) > 1 and (insts[inst].unit, port) not in reported:
            reported.add((insts[inst].unit, port))
            # reported at the last writer: the one that came in addition
            ln = next((x for x in reversed(links) if x.dst == inst and x.dst_port == port), None)
            line = ln.conn.loc.line if ln else insts[inst].spec.loc.line
            key = ln.conn.key if ln else f"units.{insts[inst].unit}"
            probs.add(line, key, f"input {inst}.{port} has {len(ds)} writers: {'; '.join(ds)} "
                                 f"(one writer per input; sum signals in a unit)")
    missing: dict[str, list[str]] = {}
    for inst in insts.values():
        for port in inst.iface.inputs:
            if (inst.name, port) not in drivers:
                missing.setdefault(f"{inst.unit}.{port}", []).append(inst.member or inst.name)
    for up, who in missing.items():
        unit, port = up.split(".", 1)
        spec = scen.units[unit]
        which = "" if spec.for_each is None else (
            f" (members: {', '.join(who[:4])}{' ...' if len(who) > 4 else ''})")
        probs.add(spec.loc.line, f"units.{unit}", f"input '{port}' is not connected{which}; "
                  f"connect it or hold it under inputs: {{{port}: value}}")

    # recorders
    recs: dict[str, list[RecordedSignal]] = {}
    rper = {}
    seen_sig = {}
    for rname, r in scen.record.items():
        rper[rname] = period_ticks(r.rate, base)
        recs[rname] = []
        for ep, loc in r.signals:
            sig = _resolve_record(scen, ep, insts, ifaces, layouts, probs, loc, rname)
            if sig is None:
                continue
            if sig.name in seen_sig:
                probs.add(loc.line, f"record.{rname}.signals", f"'{sig.name}' is already recorded "
                          f"by '{seen_sig[sig.name]}' (record each signal once)")
                continue
            seen_sig[sig.name] = rname
            recs[rname].append(sig)

    if probs:
        return None

    periods = {n: period_ticks(i.spec.rate, base) for n, i in insts.items()}
    order, stale = _order(insts, links, probs, scen)
    if order is None:
        return None
    w = Wiring(base, nt, ifaces, {n: insts[n] for n in order}, order, periods, links, consts,
               layouts, recs, rper, stale=stale)
    w.loops = _loops(w, scen)
    scen.wiring = w
    return w


def _role_ports(scen: Scenario, unit: str, ifaces: dict[str, UnitInterface]
                ) -> tuple[dict[str, str | None], dict[str, str | None]]:
    """The ports the scenario uses on ``unit``, each with the SI unit the other
    end of its connections has (None where nothing says: a source, a constant,
    a recorder, a connection with a gain or ``unit_check: false``, a unit
    string the vendor unit table does not read)."""
    from fmus.si_units import UnitError as SiUnitError, parse_unit

    def si(iface, group, port):
        ps = getattr(iface, group).get(port) if iface is not None else None
        if ps is None or ps.unit in ("", "1", None):
            return None
        try:
            parse_unit(ps.unit)
        except SiUnitError:
            return None
        return ps.unit

    def iface_of(name):
        # a unit not described yet (another vendor FMU): its interface from the
        # archive alone, best effort (its own check reports what is wrong with it)
        if name not in ifaces and name in scen.units:
            try:
                ifaces[name] = describe_unit(scen.units[name])
            except Exception:  # noqa: BLE001
                ifaces[name] = None
        return ifaces.get(name)

    ins: dict[str, str | None] = {p: None for p in scen.units[unit].inputs}
    outs: dict[str, str | None] = {}
    for c in scen.connections:
        checked = c.unit_check and c.gain == 1.0
        if c.dst.unit == unit:
            u = si(iface_of(c.src.unit), "outputs", c.src.port) if checked else None
            ins[c.dst.port] = ins.get(c.dst.port) or u
        if c.src.unit == unit:
            u = si(iface_of(c.dst.unit), "inputs", c.dst.port) if checked else None
            outs[c.src.port] = outs.get(c.src.port) or u
    for r in scen.record.values():
        for ep, _ in r.signals:
            if ep.unit == unit:
                outs.setdefault(ep.port, None)
    return ins, outs


def _vendor_checks(scen: Scenario, probs: Problems, ifaces: dict[str, UnitInterface]) -> set[str]:
    """:func:`orchestrator.vendor.check.check_fmu` on every ``fmu:`` unit against
    the role the scenario gives it (the ports it uses, with the SI units of
    the units at their other ends; its parameters; its rate); returns the
    units with errors. Each problem is reported as ``file:line: key: message``
    with the key from the vendor check (``units.plant.port_map.torque``) and
    the line of that entry."""
    failed = set()
    units = [(n, s) for n, s in scen.units.items() if s.fmu is not None and s.fmu.is_file()]
    if not units:
        return failed
    try:
        from .vendor.check import FmuRole, check_fmu
        from .vendor.port_map import as_port_map
    except ImportError:
        return failed
    known = dict(ifaces)          # plus vendor units described on the way (not kept)
    for name, spec in units:
        key0 = f"units.{name}"

        def line_of_key(key: str) -> int:
            rest = key[len(key0) + 1:] if key.startswith(key0 + ".") else ""
            head, _, tail = rest.partition(".")
            port = tail.split(".")[0]
            if head == "port_map":
                return spec.port_map_lines.get(port) or (spec.port_map_loc or spec.loc).line
            if head == "parameters" and port in spec.parameters:
                return spec.parameters[port].loc.line
            return spec.loc.line

        ins, outs = _role_ports(scen, name, known)
        params = {p: float(pv.value) for p, pv in spec.parameters.items() if pv.column is None}
        try:
            pmap = as_port_map(spec.port_map, f"{key0}.port_map") if spec.port_map else None
        except ValueError as e:
            # the message starts with the key of the bad entry: "units.p.port_map.q: ..."
            key, _, msg = str(e).partition(": ")
            if not key.startswith(key0):
                key, msg = f"{key0}.port_map", str(e)
            probs.add(line_of_key(key), key, msg)
            failed.add(name)
            continue
        role = FmuRole(inputs=ins, outputs=outs, parameters=params,
                       rate=spec.rate, kinds=("ME",) if spec.kind == "model_exchange" else
                       (("CS", "ME") if spec.isolate else ("CS",)), where=key0)
        for p in check_fmu(spec.fmu, role, port_map=pmap):
            key = str(p.where) or key0
            if getattr(p, "severity", "error") != "error":
                scen.warnings.append(f"{spec.loc.file}:{line_of_key(key)}: {key}: warning: {p.message}")
                continue
            sugg = f" (the FMU offers: {', '.join(p.suggestions)})" if p.suggestions else ""
            probs.add(line_of_key(key), key, p.message + sugg)
            failed.add(name)
    return failed


def _ports_text(iface: UnitInterface, group: str) -> str:
    return valid_list(getattr(iface, group))



def _type_mismatch(ep, type_name: str) -> str:
    return f"type mismatch: '{ep}' is {type_name}; only Real/Float64 ports can be connected"


def _member_problem(ep, members, set_name: str | None = None) -> str | None:
    """The message for an endpoint naming a member its unit does not have, else None."""
    if ep.member is None or (members is not None and ep.member in members):
        return None
    where = f" (set {set_name})" if set_name else ""
    return (f"'{ep.member}' is not a member of {ep.unit}"
            + (f"{where}{closest(ep.member, members)}" if members else " (not replicated)"))

def _resolve_connection(scen, c: ConnectionSpec, insts, ifaces, layouts, probs) -> list[Link]:
    line, key = c.loc.line, c.key
    # destination
    dst = c.dst
    if dst.unit in scen.sources:
        probs.add(line, key, f"'{dst}': a source cannot be a destination (connect it as 'from')")
        return []
    if dst.unit not in scen.units:
        names = list(scen.units) + list(scen.sources)
        probs.add(line, key, f"no unit '{dst.unit}' (valid: {valid_list(names)}){closest(dst.unit, names)}")
        return []
    dspec, difa = scen.units[dst.unit], ifaces[dst.unit]
    if dst.port in difa.non_real:
        probs.add(line, key, _type_mismatch(dst, difa.non_real[dst.port].type))
        return []
    if dst.port not in difa.inputs:
        if dst.port in difa.outputs:
            probs.add(line, key, f"causality: '{dst}' is an output; a connection ends at an "
                                 f"input (inputs: {_ports_text(difa, 'inputs')})")
        elif dst.port in difa.parameters:
            probs.add(line, key, f"causality: '{dst}' is a parameter; set it under "
                                 f"units.{dst.unit}.parameters (inputs: {_ports_text(difa, 'inputs')})")
        else:
            probs.add(line, key, f"'{dst.port}' is not a port of {dst.unit} ({dspec.source_text}; "
                                 f"inputs: {_ports_text(difa, 'inputs')}){closest(dst.port, difa.inputs)}")
        return []
    dmembers = scen.members(dspec.for_each)
    bad = _member_problem(dst, dmembers, dspec.for_each)
    if bad:
        probs.add(line, key, bad)
        return []
    # source side
    src = c.src
    if src.unit in scen.sources:
        s = scen.sources[src.unit]
        if src.port not in s.ports:
            probs.add(line, key, f"source '{src.unit}' has no port '{src.port}' (ports: "
                                 f"{valid_list(s.ports)}){closest(src.port, s.ports)}")
            return []
        smembers, sset, kind = scen.members(s.for_each), s.for_each, "source"
        sunit_ports = None
    elif src.unit in scen.units:
        sspec, sifa = scen.units[src.unit], ifaces[src.unit]
        if src.port in sifa.non_real:
            probs.add(line, key, _type_mismatch(src, sifa.non_real[src.port].type))
            return []
        if src.port not in sifa.outputs:
            if src.port in sifa.inputs:
                probs.add(line, key, f"causality: '{src}' is an input; a connection starts at an "
                                     f"output (outputs: {_ports_text(sifa, 'outputs')})")
            else:
                probs.add(line, key, f"'{src.port}' is not a port of {src.unit} "
                          f"({sspec.source_text}; outputs: {_ports_text(sifa, 'outputs')})"
                          f"{closest(src.port, sifa.outputs)}")
            return []
        smembers, sset, kind = scen.members(sspec.for_each), sspec.for_each, "unit"
        sunit_ports = sifa
    else:
        names = list(scen.units) + list(scen.sources)
        probs.add(line, key, f"no unit or source '{src.unit}' (valid: {valid_list(names)})"
                             f"{closest(src.unit, names)}")
        return []
    bad = _member_problem(src, smembers)
    if bad:
        probs.add(line, key, bad)
        return []
    # types and units
    sp = sunit_ports.outputs[src.port] if sunit_ports else None
    dp = difa.inputs[dst.port]
    for p, ep in ((sp, src), (dp, dst)):
        if p is not None and p.type not in ("Real", "Float64", "Float32"):
            probs.add(line, key, _type_mismatch(ep, p.type))
            return []
    if sp is not None and c.unit_check and c.gain == 1.0 and _unit_differs(sp.unit, dp.unit):
        probs.add(line, key, f"unit mismatch: '{src}' is in {sp.unit}, '{dst}' in {dp.unit} "
                             f"(convert with gain:, or set unit_check: false if intended)")
        return []
    # member pairing
    pairs: list[tuple[str | None, str | None]] = []
    if src.member is not None or smembers is None:
        dsts = [dst.member] if dst.member is not None else (dmembers or [None])
        pairs = [(src.member, d) for d in dsts]
    else:
        if dst.member is not None:
            probs.add(line, key, f"'{src}' has one value per member of '{sset}'; pick one "
                                 f"('{src.unit}[member].{src.port}') to drive '{dst}'")
            return []
        if dmembers is None:
            probs.add(line, key, f"'{src}' is replicated over '{sset}' but '{dst.unit}' is not; "
                                 f"pick a member: '{src.unit}[member].{src.port}'")
            return []
        if dspec.for_each != sset:
            probs.add(line, key, f"'{src.unit}' is replicated over '{sset}', '{dst.unit}' over "
                                 f"'{dspec.for_each}': member-wise connections need the same set")
            return []
        pairs = [(m, m) for m in dmembers]
    out = []
    for sm, dm in pairs:
        dinst = dst.unit if dm is None else f"{dst.unit}[{dm}]"
        gain, offset = c.gain, c.offset
        if sp is not None and (sp.scale != 1.0 or sp.offset != 0.0):
            # the slot holds the FMU value: SI = scale*x + offset
            gain, offset = c.gain * sp.scale, c.gain * sp.offset + c.offset
        if dp.scale != 1.0 or dp.offset != 0.0:
            gain, offset = gain / dp.scale, (offset - dp.offset) / dp.scale
        if kind == "source":
            col = layouts[src.unit].columns.index((src.port, sm))
            out.append(Link(dinst, dst.port, "source", src.unit, src.port, col, gain, offset,
                            c.delay, c))
        else:
            sinst = src.unit if sm is None else f"{src.unit}[{sm}]"
            out.append(Link(dinst, dst.port, "unit", sinst, src.port, -1, gain, offset, c.delay, c))
    return out


def _unit_differs(a: str, b: str) -> bool:
    blank = ("", "1", None)
    return a not in blank and b not in blank and a != b


def _resolve_record(scen, ep: Endpoint, insts, ifaces, layouts, probs, loc, rname):
    key = f"record.{rname}.signals"
    if ep.unit in scen.sources:
        s = scen.sources[ep.unit]
        if ep.port not in s.ports:
            probs.add(loc.line, key, f"source '{ep.unit}' has no port '{ep.port}' (ports: "
                                     f"{valid_list(s.ports)}){closest(ep.port, s.ports)}")
            return None
        members = scen.members(s.for_each)
        lay = layouts[ep.unit]
        if ep.member is not None:
            if members is None or ep.member not in members:
                probs.add(loc.line, key, f"'{ep.member}' is not a member of source {ep.unit}")
                return None
            return RecordedSignal(str(ep), [("source", ep.unit, ep.port,
                                             lay.columns.index((ep.port, ep.member)))], None)
        cols = [("source", ep.unit, ep.port, lay.columns.index((ep.port, m)))
                for m in (members or [None])]
        return RecordedSignal(str(ep), cols, members)
    if ep.unit not in scen.units:
        names = list(scen.units) + list(scen.sources)
        probs.add(loc.line, key, f"record of unknown signal '{ep}': no unit or source "
                                 f"'{ep.unit}' (valid: {valid_list(names)}){closest(ep.unit, names)}")
        return None
    spec, iface = scen.units[ep.unit], ifaces[ep.unit]
    if ep.port not in iface.outputs:
        what = "an input (record the output that drives it)" if ep.port in iface.inputs else \
            "not an output"
        probs.add(loc.line, key, f"record of unknown signal '{ep}': '{ep.port}' is {what} of "
                  f"{ep.unit} (outputs: {valid_list(iface.outputs)}){closest(ep.port, iface.outputs)}")
        return None
    members = scen.members(spec.for_each)
    unit = iface.outputs[ep.port].unit
    if ep.member is not None:
        bad = _member_problem(ep, members)
        if bad:
            probs.add(loc.line, key, bad)
            return None
        return RecordedSignal(str(ep), [("unit", f"{ep.unit}[{ep.member}]", ep.port, -1)], None, unit)
    if members is None:
        return RecordedSignal(str(ep), [("unit", ep.unit, ep.port, -1)], None, unit)
    return RecordedSignal(str(ep), [("unit", f"{ep.unit}[{m}]", ep.port, -1) for m in members],
                          members, unit)


def _order(insts: dict[str, Instance], links: list[Link], probs: Problems, scen: Scenario):
    """Topological order over hard edges, soft edges where they keep it acyclic."""
    hard: dict[str, set[str]] = {n: set() for n in insts}
    soft_links = []
    hard_links = []
    for ln in links:
        if ln.src_kind != "unit" or ln.delay:
            continue
        feeds = any(ln.dst_port in deps for deps in insts[ln.dst].iface.feedthrough.values())
        if feeds:
            hard[ln.src].add(ln.dst)
            hard_links.append(ln)
        else:
            soft_links.append(ln)
    cyc = _find_cycle(hard)
    if cyc is not None:
        units = []
        for n in cyc:
            if insts[n].unit not in units:
                units.append(insts[n].unit)
        conns = [ln for ln in hard_links if ln.src in cyc and ln.dst in cyc]
        first = min(conns, key=lambda ln: ln.conn.loc.line)
        path = " -> ".join(cyc + [cyc[0]])
        texts = sorted({f"'{ln.conn}' (line {ln.conn.loc.line})" for ln in conns})
        probs.add(first.conn.loc.line, first.conn.key,
                  f"algebraic loop through units {', '.join(units)}: {path}; every connection "
                  f"in it has direct feedthrough ({'; '.join(texts)}); break it with delay: 1 on "
                  f"one of them")
        return None, []
    graph = {n: set(s) for n, s in hard.items()}
    stale = []
    for ln in soft_links:
        if ln.dst == ln.src or _reaches(graph, ln.dst, ln.src):
            stale.append(ln)
        else:
            graph[ln.src].add(ln.dst)
    indeg = {n: 0 for n in insts}
    for n, succ in graph.items():
        for m in succ:
            indeg[m] += 1
    keyf = {n: (i.position, i.index if i.index is not None else -1, n) for n, i in insts.items()}
    heap = [keyf[n] for n, d in indeg.items() if d == 0]
    heapq.heapify(heap)
    order = []
    while heap:
        n = heapq.heappop(heap)[2]
        order.append(n)
        for m in graph[n]:
            indeg[m] -= 1
            if indeg[m] == 0:
                heapq.heappush(heap, keyf[m])
    return order, stale


def _reaches(graph, a, b) -> bool:
    stack, seen = [a], {a}
    while stack:
        n = stack.pop()
        if n == b:
            return True
        for m in graph[n]:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    return False


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    color = {n: 0 for n in graph}
    parent = {}
    for root in graph:
        if color[root]:
            continue
        stack = [(root, iter(sorted(graph[root])))]
        color[root] = 1
        while stack:
            n, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                color[n] = 2
                stack.pop()
                continue
            if color[nxt] == 1:
                cyc = [nxt]
                for m, _ in reversed(stack):
                    if m == nxt:
                        break
                    cyc.append(m)
                return [cyc[0]] + list(reversed(cyc[1:]))
            if color[nxt] == 0:
                color[nxt] = 1
                parent[nxt] = n
                stack.append((nxt, iter(sorted(graph[nxt]))))
    return None


def _loops(w: Wiring, scen: Scenario, limit: int = 50) -> list[Loop]:
    """Feedback loops between scenario units and their worst-case latency."""
    pos = {n: i for i, n in enumerate(w.order)}
    stale_ids = {id(ln) for ln in w.stale}
    unit_period = {u: w.periods[next(n for n, i in w.instances.items() if i.unit == u)]
                   for u in scen.units}
    edges: dict[tuple[str, str], tuple[int, str]] = {}   # (a, b) -> (age ticks, why)
    for ln in w.links:
        if ln.src_kind != "unit":
            continue
        a, b = w.instances[ln.src].unit, w.instances[ln.dst].unit
        pa, pb = unit_period[a], unit_period[b]
        is_stale = id(ln) in stale_ids or (ln.delay == 0 and pos[ln.dst] < pos[ln.src])
        age = pa if is_stale else pa - math.gcd(pa, pb)
        why = []
        if is_stale:
            why.append("consumer runs first: reads the previous exchange")
        elif age:
            why.append("hold from a slower rate")
        if ln.delay:
            age += pb
            why.append("delay: 1")
        if (a, b) not in edges or edges[(a, b)][0] < age:
            edges[(a, b)] = (age, ", ".join(why) or "same tick")
    succ: dict[str, list[str]] = {}
    for a, b in edges:
        succ.setdefault(a, []).append(b)
    names = list(scen.units)
    loops = []

    def dfs(start, node, path):
        if len(loops) >= limit:
            return
        for nxt in sorted(succ.get(node, [])):
            if nxt == start:
                loops.append(list(path))
            elif nxt not in path and names.index(nxt) > names.index(start):
                dfs(start, nxt, path + [nxt])

    for s in names:
        dfs(s, s, [s])
    out = []
    for cyc in loops:
        ages, detail = [], []
        for a, b in zip(cyc, cyc[1:] + cyc[:1]):
            age, why = edges[(a, b)]
            ages.append(age)
            detail.append(f"{a} -> {b}: {float(Fraction(age) / w.base_rate) * 1e3:g} ms ({why})")
        out.append(Loop(cyc, sum(1 for x in ages if x), float(Fraction(sum(ages)) / w.base_rate),
                        detail))
    return out


def check_report(w: Wiring, scen: Scenario) -> str:
    """What ``cosim check`` prints: rates, execution order per tick pattern, loops."""
    from .schedule import tick_patterns
    lines = [f"scenario '{scen.name}': {len(w.instances)} unit instances, "
             f"{len(scen.sources)} sources, {sum(len(v) for v in w.recorders.values())} recorded "
             f"signals",
             f"base rate {w.base_rate} Hz, trial {float(scen.duration_s):g} s = {w.n_ticks} ticks"]
    for name, spec in scen.units.items():
        n = sum(1 for i in w.instances.values() if i.unit == name)
        per = w.periods[next(i for i, v in w.instances.items() if v.unit == name)]
        lines.append(f"  unit {name}: {spec.source_text}, {spec.rate} Hz (every {per} ticks)"
                     + (f", x{n} over '{spec.for_each}'" if spec.for_each else ""))
    for name, lay in w.sources.items():
        lines.append(f"  source {name}: {scen.sources[name].rate} Hz (every {lay.period} ticks), "
                     f"{len(lay.columns)} columns")
    # order per tick pattern, compactly on scenario units
    unit_order = []
    for n in w.order:
        u = w.instances[n].unit
        if u not in unit_order:
            unit_order.append(u)
    uper = {u: w.periods[next(n for n in w.order if w.instances[n].unit == u)] for u in unit_order}
    hp, pats = tick_patterns(uper, unit_order)
    lines.append(f"execution order per tick (hyperperiod {hp} ticks = "
                 f"{float(Fraction(hp) / w.base_rate) * 1e3:g} ms):")
    for p in pats:
        ticks = ", ".join(str(t) for t in p.ticks[:6]) + (" ..." if len(p.ticks) > 6 else "")
        lines.append(f"  ticks {ticks} ({len(p.ticks)}/{hp}): {' -> '.join(p.due)}")
    if w.stale:
        lines.append("connections read from the previous exchange (feedback):")
        for c in sorted({str(ln.conn) for ln in w.stale}):
            lines.append(f"  {c}")
    if w.loops:
        lines.append("feedback loops (worst-case latency around the loop):")
        for lp in w.loops:
            lines.append(f"  {' -> '.join(lp.units + lp.units[:1])}: {lp.boundaries} "
                         f"boundar{'y' if lp.boundaries == 1 else 'ies'}, "
                         f"{lp.latency_s * 1e3:g} ms")
            lines.extend(f"      {d}" for d in lp.detail)
    else:
        lines.append("no feedback loops")
    return "\n".join(lines)
