"""Scenario YAML -> typed :class:`Scenario`, validated before anything runs.

The format is documented in ``orchestrator/README.md``; the definitions below
(:data:`SCENARIO_SPEC`) are the single source of both the validation and the
JSON Schema (``cosim schema`` / ``python -m orchestrator.scenario --schema``,
checked in as ``scenarios/scenario.schema.json``).

Loading has two layers. :func:`load_scenario` checks the shape of the file
(unknown keys, types, rates, files, table columns, connection syntax) and,
unless ``wiring=False``, the wiring against the units' real interfaces
(:mod:`orchestrator.wiring`: unknown ports, causality, two writers, unconnected
inputs, unit mismatches, algebraic loops). Every problem of every stage is
collected and raised as one :class:`ScenarioError`, each line
``file:line: key.path: message (valid: ...)``.
"""
from __future__ import annotations

import csv
import hashlib
import json
import re
import sys
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np
import yaml

from .spec import (Any_, Field, ListOf, MapOf, Obj, OneOf, Problems, Rate, Scalar, as_fraction,
                   closest, get, items, line_of, merge_nodes, plain, valid_list)


class ScenarioError(ValueError):
    """Bad scenario: every problem found, one per line."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        n = len(self.problems)
        super().__init__(f"{n} problem{'s' if n != 1 else ''} in the scenario:\n"
                         + "\n".join("  " + p for p in self.problems))


# ---------------------------------------------------------------------------------------
# definitions (validation + JSON Schema)

_number = Scalar("number")
_name = Scalar("str")

#: values of the ``noise`` key (scenario and unit); see :func:`noise_plan`
NOISE_MODES = ("repeatable", "per_trial")
_NOISE = Scalar("str", enum=list(NOISE_MODES))

PARAM_SPEC = OneOf(
    _number,
    Obj({"column": Field(_name, True, "column of the for_each set's table"),
         "scale": Field(_number, doc="multiply the column value (default 1)"),
         "where": Field(_name, doc="boolean column: scale only members where it is true")}),
    doc="a number (SI) or {column: name, scale: s, where: boolean_column}")

UNIT_SPEC = Obj({
    "builtin": Field(_name, doc="built-in FMU: HydraulicJoint, ValveController, CascadePPI"),
    "fmu": Field(_name, doc="path of an FMI 2.0/3.0 FMU, relative to the scenario file"),
    "python": Field(_name, doc="in-process unit factory 'package.module:Class'"),
    "fmi_version": Field(Scalar("int", enum=[2, 3]), doc="FMI version of a built-in FMU",
                         default=2),
    "rate": Field(Rate(), True, "communication rate, Hz"),
    "for_each": Field(_name, doc="replicate over the members of this set"),
    "parameters": Field(MapOf(PARAM_SPEC, "parameter"), doc="parameter/start values, SI"),
    "inputs": Field(MapOf(PARAM_SPEC, "input"), doc="inputs held at a constant value, SI"),
    "settings": Field(Any_(), doc="keyword arguments of a python unit's factory"),
    "port_map": Field(Any_(), doc="scenario port -> FMU variable (vendor FMUs)"),
    "kind": Field(Scalar("str", enum=["co_simulation", "model_exchange"]),
                  doc="FMU interface to use", default="co_simulation"),
    "isolate": Field(Scalar("bool"), doc="run the FMU in a separate process"),
    "timeout_s": Field(Scalar("number", exclusive_minimum=0),
                       doc="isolate: true: per-step timeout, s (10 s by default)"),
    "startup_timeout_s": Field(Scalar("number", exclusive_minimum=0),
                               doc="isolate: true: limit for starting the worker and setting "
                                   "the FMU up, s (30 s by default)"),
    "noise": Field(_NOISE, doc="per_trial: new sensor noise every trial (an FMU's tunable "
                              "'seed' set from (seed, instance, trial) after each reset; a "
                              "python unit's set_trial(i)); repeatable: the same every trial "
                              "(python units: set_trial(0)); default: the scenario's noise"),
}, doc="one unit (or one per set member)", one_of=["builtin", "fmu", "python"])

SET_SPEC = Obj({
    "members": Field(ListOf(_name, 1), doc="member names (or the subset of the table to use)"),
    "table": Field(_name, doc="CSV with one row per member (per-member parameters)"),
    "key": Field(_name, doc="table column naming the members", default="name"),
}, doc="a named set of members (the joints)")

SOURCE_SPEC = Obj({
    "file": Field(_name, doc="CSV (header row) or NPZ; absent: zeros until a stage or block "
                             "supplies the table"),
    "rate": Field(Rate(), True, "rate the rows are played at, Hz"),
    "time_column": Field(_name, doc="time column, s; the data are resampled (linear) onto "
                                    "the rate's grid"),
    "for_each": Field(_name, doc="one column per member"),
    "ports": Field(MapOf(_name, "port"), doc="port -> column; '{member}' in a column name "
                                             "expands per member"),
}, doc="signal player from a data file")

CONNECTION_SPEC = OneOf(
    Scalar("str"),
    Obj({"from": Field(_name, True, "unit.port or source.port"),
         "to": Field(_name, True, "unit.port (an input)"),
         "gain": Field(_number, doc="to = gain*from + offset", default=1.0),
         "offset": Field(_number, doc="to = gain*from + offset, SI", default=0.0),
         "delay": Field(Scalar("int", enum=[0, 1]), doc="1: explicit one-step delay "
                                                         "(else zero-order hold)", default=0),
         "unit_check": Field(Scalar("bool"), doc="false: allow different units", default=True)}),
    doc="'a.port -> b.port' or {from, to, gain, offset, delay}")

RECORDER_SPEC = Obj({
    "rate": Field(Rate(), True, "sample rate, Hz"),
    "signals": Field(ListOf(_name, 1), True, "unit.port or source.port (all members of a "
                                             "replicated unit)"),
})

BLOCK_SPEC = Obj({
    "block": Field(_name, True, "registered block name"),
    "settings": Field(Any_(), doc="the block's settings"),
}, doc="a between-trial block")

CAMPAIGN_SPEC = Obj({
    "max_trials": Field(Scalar("int", minimum=1), True, "upper bound on trials"),
    "stop": Field(Scalar("str", enum=["error-increased", "max-trials", "converged"]),
                  doc="stop rule on the learning block's metric", default="error-increased"),
    "tolerance": Field(Scalar("number", minimum=0), doc="'converged': metric below this"),
    "blocks": Field(ListOf(BLOCK_SPEC), doc="run after each trial in order (estimators, then "
                                            "the learning block, which gives the metric)"),
})

STAGE_SPEC = Obj({
    "name": Field(_name, True, "stage name (its run directory)"),
    "kind": Field(_name, True, "'campaign', 'trial' or a registered stage procedure"),
    "overrides": Field(Any_(), doc="partial scenario merged onto the top level"),
    "settings": Field(Any_(), doc="the procedure's settings"),
    "tables_from": Field(ListOf(_name), doc="earlier stages whose output tables replace "
                                           "source tables"),
})

SCENARIO_SPEC = Obj({
    "name": Field(_name, True, "scenario name (summary.json 'scenario')"),
    "description": Field(_name),
    "seed": Field(Scalar("int", minimum=0), doc="root of every random source", default=0),
    "noise": Field(_NOISE, doc="default of the units' noise: per_trial applies to every unit "
                              "that has a noise seed (an FMU 'seed' parameter, a python unit's "
                              "set_trial); absent: FMUs repeat their noise, python units get "
                              "set_trial(i)"),
    "duration_s": Field(Rate("s"), True, "trial length, s"),
    "modules": Field(ListOf(_name), doc="Python modules registering blocks/stages/figures"),
    "sets": Field(MapOf(SET_SPEC, "set")),
    "units": Field(MapOf(UNIT_SPEC, "unit"), True),
    "sources": Field(MapOf(SOURCE_SPEC, "source")),
    "connections": Field(ListOf(CONNECTION_SPEC)),
    "record": Field(MapOf(RECORDER_SPEC, "recorder")),
    "campaign": Field(CAMPAIGN_SPEC),
    "stages": Field(ListOf(STAGE_SPEC)),
    "report": Field(Any_(), doc="settings for cosim report (figures)"),
}, doc="ilc-cosim scenario")


def json_schema() -> dict:
    """The JSON Schema of scenario files (draft 2020-12).

    >>> s = json_schema()
    >>> sorted(s["required"])
    ['duration_s', 'name', 'units']
    """
    s = SCENARIO_SPEC.schema()
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://ilc-cosim/scenario.schema.json", "title": "ilc-cosim scenario", **s}


# ---------------------------------------------------------------------------------------
# typed scenario


@dataclass(frozen=True)
class Loc:
    file: str
    line: int

    def __str__(self):
        return f"{self.file}:{self.line}"


@dataclass
class ParamValue:
    """A parameter value: a constant, or a column of the set's table."""

    value: float | None = None
    column: str | None = None
    scale: float = 1.0
    where: str | None = None
    loc: Loc | None = None

    def resolve(self, table: dict[str, list] | None, index: int | None) -> float:
        if self.column is None:
            return float(self.value)
        v = to_float(table[self.column][index])
        if self.where is None or to_bool(table[self.where][index]):
            v *= self.scale
        return v


@dataclass
class SetSpec:
    name: str
    members: list[str]
    table: dict[str, list] | None       # column -> per-member values (member order)
    table_file: Path | None
    loc: Loc


@dataclass
class UnitSpec:
    name: str
    loc: Loc
    rate: Fraction
    builtin: str | None = None
    fmu: Path | None = None
    python: str | None = None
    fmi_version: int = 2
    for_each: str | None = None
    parameters: dict[str, ParamValue] = field(default_factory=dict)
    inputs: dict[str, ParamValue] = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    port_map: object = None              # raw mapping, parsed by orchestrator.vendor
    port_map_loc: Loc | None = None
    #: line of each port map entry (problems name the entry's own line)
    port_map_lines: dict[str, int] = field(default_factory=dict)
    kind: str = "co_simulation"
    isolate: bool = False
    timeout_s: float | None = None
    startup_timeout_s: float | None = None
    #: "repeatable", "per_trial" or None (the scenario's); its line and key path
    noise: str | None = None
    noise_loc: Loc | None = None
    noise_key: str = ""

    @property
    def source_text(self) -> str:
        return (f"builtin: {self.builtin}" if self.builtin else
                f"fmu: {self.fmu}" if self.fmu else f"python: {self.python}")


@dataclass
class SourceSpec:
    name: str
    loc: Loc
    rate: Fraction
    file: Path | None
    for_each: str | None
    ports: dict[str, str]               # port -> column (template)
    time_column: str | None = None
    #: port -> (n_rows,) or (n_rows, n_members) array, loaded at validation (None: zeros)
    data: dict[str, np.ndarray] | None = None


@dataclass(frozen=True)
class Endpoint:
    """``unit.port``, ``unit[member].port``."""

    unit: str
    port: str
    member: str | None = None

    def __str__(self):
        m = f"[{self.member}]" if self.member is not None else ""
        return f"{self.unit}{m}.{self.port}"


_ENDPOINT = re.compile(r"^\s*([A-Za-z0-9_]+)(?:\[([^\]]+)\])?\.([A-Za-z0-9_.\[\]]+)\s*$")


def parse_endpoint(text: str) -> Endpoint | None:
    """``"joint[l_elbow].theta"`` -> Endpoint; None if malformed.

    >>> parse_endpoint("joint[l_elbow].theta")
    Endpoint(unit='joint', port='theta', member='l_elbow')
    """
    m = _ENDPOINT.match(str(text))
    if not m:
        return None
    return Endpoint(m.group(1), m.group(3), m.group(2))


@dataclass
class ConnectionSpec:
    src: Endpoint
    dst: Endpoint
    loc: Loc
    gain: float = 1.0
    offset: float = 0.0
    delay: int = 0
    unit_check: bool = True
    key: str = ""

    def __str__(self):
        extra = "".join([f" gain={self.gain:g}" if self.gain != 1 else "",
                         f" offset={self.offset:g}" if self.offset else "",
                         " delay=1" if self.delay else ""])
        return f"{self.src} -> {self.dst}{extra}"


@dataclass
class RecorderSpec:
    name: str
    loc: Loc
    rate: Fraction
    signals: list[tuple[Endpoint, Loc]]


@dataclass
class BlockSpec:
    block: str
    loc: Loc
    settings: dict
    #: setting name -> line (messages about one setting point at it)
    setting_lines: dict = field(default_factory=dict)


@dataclass
class CampaignSpec:
    loc: Loc
    max_trials: int
    stop: str = "error-increased"
    tolerance: float | None = None
    blocks: list[BlockSpec] = field(default_factory=list)


@dataclass
class StageSpec:
    name: str
    kind: str
    loc: Loc
    settings: dict
    tables_from: list[str]
    #: the scenario as this stage sees it (top level merged with its overrides)
    scenario: "Scenario | None" = None
    #: False if its overrides had problems (its wiring is then not checked)
    built: bool = True


@dataclass
class Scenario:
    """A loaded, validated scenario. Paths are absolute; values SI."""

    name: str
    path: Path
    sha256: str
    seed: int
    duration_s: Fraction
    units: dict[str, UnitSpec]
    sets: dict[str, SetSpec] = field(default_factory=dict)
    sources: dict[str, SourceSpec] = field(default_factory=dict)
    connections: list[ConnectionSpec] = field(default_factory=list)
    record: dict[str, RecorderSpec] = field(default_factory=dict)
    campaign: CampaignSpec | None = None
    stages: list[StageSpec] = field(default_factory=list)
    modules: list[str] = field(default_factory=list)
    description: str = ""
    report: dict = field(default_factory=dict)
    #: filled by orchestrator.wiring when the wiring is checked
    wiring: object = None
    duration_line: int = 1
    #: non-fatal findings (vendor FMU warnings), printed by cosim check
    warnings: list[str] = field(default_factory=list)
    #: top-level ``noise`` ("repeatable", "per_trial" or None: not given), its line and key
    noise: str | None = None
    noise_line: int = 1
    noise_key: str = "noise"

    def members(self, set_name: str | None) -> list[str] | None:
        return None if set_name is None else self.sets[set_name].members


# ---------------------------------------------------------------------------------------
# helpers


def to_float(v) -> float:
    if isinstance(v, str) and v.strip().lower() in ("true", "yes"):
        return 1.0
    if isinstance(v, str) and v.strip().lower() in ("false", "no"):
        return 0.0
    return float(v)


def to_bool(v) -> bool:
    if isinstance(v, str):
        s = v.strip().lower()
        if s in ("true", "yes", "1", "1.0"):
            return True
        if s in ("false", "no", "0", "0.0", ""):
            return False
        raise ValueError(f"{v!r} is not a boolean (true/false/1/0)")
    return bool(v)


def read_csv_columns(path: Path) -> dict[str, list[str]]:
    """Columns of a CSV file with a header row (values as strings)."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: empty CSV")
    header = [h.strip() for h in rows[0]]
    cols = {h: [] for h in header}
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise ValueError(f"{path}: row {i} has {len(r)} fields, the header {len(header)}")
        for h, v in zip(header, r):
            cols[h].append(v.strip())
    return cols


def _loc(probs: Problems, node) -> Loc:
    return Loc(probs.file, line_of(node))


def _get_plain(node, key, default=None):
    n = get(node, key)
    return default if n is None else plain(n)


# ---------------------------------------------------------------------------------------
# loading


def load_scenario(path, wiring: bool = True, overrides: str | None = None) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file.
    wiring : bool
        Also check the wiring against the units' interfaces (needs the FMUs:
        built-ins are built on demand).

    Returns
    -------
    Scenario
        With ``stages[i].scenario`` loaded for every stage.

    Raises
    ------
    ScenarioError
        Listing every problem found, each naming file, line and key.
    """
    path = Path(path).resolve()
    shown = _display(path)
    if not path.is_file():
        raise ScenarioError([f"{shown}: no such scenario file"])
    text = path.read_text()
    probs = Problems(shown)
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = mark.line + 1 if mark else 1
        raise ScenarioError([f"{shown}:{line}: YAML syntax error: "
                             f"{getattr(e, 'problem', None) or e}"]) from None
    if root is None:
        raise ScenarioError([f"{shown}:1: empty scenario file"])
    sha = hashlib.sha256(text.encode()).hexdigest()
    SCENARIO_SPEC.check(root, "", probs)
    scen = None
    if not probs:
        scen = _build(root, path, sha, probs)
        _import_modules(scen, probs)
        top_ok = not probs
        stages = get(root, "stages")
        for i, st in enumerate(stages.value if stages is not None else []):
            _load_stage(scen, root, st, i, path, sha, probs)
        if wiring and top_ok:
            # a problem in one stage (its kind, its overrides) does not hide the
            # wiring problems of the others: each stage's system is checked if it built
            from .wiring import check_wiring
            targets = [st.scenario for st in scen.stages if st.built] if scen.stages else [scen]
            done = set()
            for s in targets:
                if s is not None and id(s) not in done:
                    done.add(id(s))
                    if check_wiring(s, probs) is not None:
                        noise_plan(s, s.wiring, probs)
    if probs:
        raise ScenarioError(_dedupe(probs.lines()))
    return scen


def noise_plan(scen: Scenario, wiring, probs: Problems) -> dict[str, str]:
    """Which unit instances repeat their noise and which draw it anew per trial.

    A unit's ``noise`` key, else the scenario's, applies to it:

    * ``per_trial`` on an FMU needs a *tunable* parameter ``seed``; after each
      trial's reset the orchestrator sets it to
      :func:`orchestrator.system.trial_seed` (scenario seed, instance name,
      trial index). The seed must then not be given under ``parameters``.
      On a python unit it needs ``set_trial(index)`` (called with the trial
      index). Not available for ``isolate: true`` and ``kind: model_exchange``
      units (no parameter can be set between trials there).
    * ``repeatable``: the same noise every trial (FMUs restore their
      post-initialization snapshot anyway; python units get ``set_trial(0)``).

    The scenario-wide key applies only to units that have a noise seed (the
    valve controller has none); a unit's own key is a demand, and a unit that
    cannot meet it is a problem. Without any key a python unit still gets
    ``set_trial(i)`` (its own non-repeatable effects, as before).

    Parameters
    ----------
    scen : Scenario
        The (stage's) scenario.
    wiring : orchestrator.wiring.Wiring
        Its checked wiring (instances and interfaces).
    probs : Problems
        Receives ``file:line: key: message`` problems.

    Returns
    -------
    dict of str to str
        Instance name -> ``"per_trial"`` or ``"repeatable"``, for the instances
        a key applies to.
    """
    plan: dict[str, str] = {}
    for name, spec in scen.units.items():
        mode = spec.noise or scen.noise
        if mode is None:
            continue
        explicit = spec.noise is not None
        line = spec.noise_loc.line if explicit else scen.noise_line
        key = spec.noise_key if explicit else scen.noise_key
        iface = wiring.interfaces[name]
        seed = iface.parameters.get("seed")
        what = f"unit '{name}' ({spec.source_text})"
        ok = True
        if mode == "per_trial":
            if spec.isolate or spec.kind == "model_exchange":
                if explicit or seed is not None:
                    probs.add(line, key, f"per_trial: {what} runs with "
                              f"{'isolate: true' if spec.isolate else 'kind: model_exchange'}, "
                              "where no parameter can be set between trials (valid for it: "
                              "repeatable)")
                ok = False
            elif spec.python is not None:
                if not callable(getattr(iface.factory, "set_trial", None)):
                    if explicit:
                        probs.add(line, key, f"per_trial: {what} has no set_trial(index) "
                                  "method to draw its noise from (valid for it: repeatable)")
                    ok = False
            elif seed is None:
                if explicit:
                    probs.add(line, key, f"per_trial needs a tunable parameter 'seed'; {what} "
                              f"has none (parameters: {valid_list(iface.parameters)}; valid "
                              "for it: repeatable)")
                ok = False
            elif seed.variability != "tunable":
                probs.add(line, key, f"per_trial needs the parameter 'seed' of {what} to be "
                          f"tunable (settable after initialization); it is "
                          f"'{seed.variability or 'fixed'}' (valid for it: repeatable)")
                ok = False
            elif "seed" in spec.parameters:
                pv = spec.parameters["seed"]
                probs.add(pv.loc.line if pv.loc else line,
                          spec.noise_key.rsplit(".", 1)[0] + ".parameters.seed",
                          f"'seed' is derived per trial (noise: per_trial at line {line}); "
                          "remove it here or make the noise repeatable")
                ok = False
        if not ok:
            continue
        for inst in wiring.instances.values():
            if inst.unit == name:
                plan[inst.name] = mode
    if scen.noise == "per_trial" and not any(m == "per_trial" for m in plan.values()) \
            and not any(u.noise == "per_trial" for u in scen.units.values()):
        probs.add(scen.noise_line, scen.noise_key, "per_trial, but no unit has a noise seed to "
                  "vary (an FMU's tunable parameter 'seed', a python unit's set_trial)")
    return plan


def _dedupe(lines):
    seen, out = set(), []
    for line in lines:
        if line not in seen:
            seen.add(line)
            out.append(line)
    return out


def _display(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _import_modules(scen: Scenario, probs: Problems):
    from . import registry
    registry.discover()
    for m in scen.modules:
        try:
            registry.import_module(m)
        except Exception as e:  # noqa: BLE001 - reported as a scenario problem
            probs.add(1, "modules", f"cannot import '{m}': {type(e).__name__}: {e}")


def _load_stage(scen: Scenario, root, node, i: int, path: Path, sha: str, probs: Problems):
    from . import registry
    name = _get_plain(node, "name")
    kind = _get_plain(node, "kind")
    kp = f"stages[{i}]"
    if kind not in ("campaign", "trial"):
        registry.lookup(registry.STAGES, kind)
    kinds = ["campaign", "trial"] + sorted(registry.STAGES)
    if kind not in kinds:
        probs.add(get(node, "kind"), f"{kp}.kind",
                  f"unknown stage kind '{kind}' (valid: {valid_list(kinds)}){closest(kind, kinds)}"
                  + registry.import_errors_text())
    earlier = [s.name for s in scen.stages]
    if name in earlier:
        probs.add(get(node, "name"), f"{kp}.name", f"stage name '{name}' given twice")
    tables_from = _get_plain(node, "tables_from", []) or []
    for t in tables_from:
        if t not in earlier:
            probs.add(get(node, "tables_from"), f"{kp}.tables_from",
                      f"'{t}' is not an earlier stage (valid: {valid_list(earlier)}){closest(t, earlier)}")
    over = get(node, "overrides")
    stage_scen = scen
    built = True
    if over is not None:
        merged = merge_nodes(root, over)
        before = len(probs.items)
        sub = Problems(probs.file)
        SCENARIO_SPEC.check(merged, "", sub)
        for p in sub.items:
            p.key = f"{kp}.overrides.{p.key}" if p.key else f"{kp}.overrides"
        probs.items.extend(sub.items)
        if len(probs.items) == before:
            stage_scen = _build(merged, path, sha, probs, prefix=f"{kp}.overrides.")
            stage_scen.stages = []
        built = len(probs.items) == before
    if kind == "campaign" and stage_scen.campaign is None:
        probs.add(node, kp, "a campaign stage needs 'campaign:' (top level or in overrides)")
    scen.stages.append(StageSpec(name, kind, _loc(probs, node),
                                 _get_plain(node, "settings", {}) or {}, list(tables_from),
                                 stage_scen, built))


def _build(root, path: Path, sha: str, probs: Problems, prefix: str = "") -> Scenario:
    """Typed objects from a shape-valid tree; checks files and cross-references."""
    base = path.parent
    sets = {}
    for name, knode, node in items(get(root, "sets")):
        sets[name] = _load_set(name, node, base, probs, f"{prefix}sets.{name}")
    units = {}
    for name, knode, node in items(get(root, "units")):
        units[name] = _load_unit(name, node, base, sets, probs, f"{prefix}units.{name}")
    sources = {}
    for name, knode, node in items(get(root, "sources")):
        if name in units:
            probs.add(knode, f"{prefix}sources.{name}", f"'{name}' is also a unit name")
        sources[name] = _load_source(name, node, base, sets, probs, f"{prefix}sources.{name}")
    conns = []
    cnode = get(root, "connections")
    for i, c in enumerate(cnode.value if cnode is not None else []):
        conn = _load_connection(c, probs, f"{prefix}connections[{i}]")
        if conn is not None:
            conn.key = f"{prefix}connections[{i}]"
            conns.append(conn)
    record = {}
    for name, knode, node in items(get(root, "record")):
        sigs = []
        snode = get(node, "signals")
        for j, s in enumerate(snode.value):
            ep = parse_endpoint(plain(s))
            if ep is None:
                probs.add(s, f"{prefix}record.{name}.signals[{j}]",
                          f"'{plain(s)}' is not 'unit.port' or 'unit[member].port'")
                continue
            sigs.append((ep, _loc(probs, s)))
        record[name] = RecorderSpec(name, _loc(probs, node), as_fraction(get(node, "rate")), sigs)
    camp = None
    cn = get(root, "campaign")
    if cn is not None:
        blocks = []
        for j, b in enumerate((get(cn, "blocks").value if get(cn, "blocks") is not None else [])):
            blocks.append(BlockSpec(plain(get(b, "block")), _loc(probs, b),
                                    _get_plain(b, "settings", {}) or {},
                                    {k: line_of(kn) for k, kn, _ in items(get(b, "settings"))}))
        camp = CampaignSpec(_loc(probs, cn), plain(get(cn, "max_trials")),
                            _get_plain(cn, "stop", "error-increased"),
                            _get_plain(cn, "tolerance"), blocks)
        if camp.stop == "converged" and camp.tolerance is None:
            probs.add(cn, f"{prefix}campaign.tolerance", "stop: converged needs a tolerance")
        _check_blocks(camp, probs, f"{prefix}campaign")
    scen = Scenario(
        name=plain(get(root, "name")), path=path, sha256=sha,
        seed=_get_plain(root, "seed", 0), duration_s=as_fraction(get(root, "duration_s")),
        units=units, sets=sets, sources=sources, connections=conns, record=record,
        campaign=camp, modules=_get_plain(root, "modules", []) or [],
        description=_get_plain(root, "description", "") or "",
        report=_get_plain(root, "report", {}) or {},
        duration_line=line_of(get(root, "duration_s")),
        noise=_get_plain(root, "noise"), noise_key=f"{prefix}noise",
        noise_line=line_of(get(root, "noise")) if get(root, "noise") is not None else 1)
    return scen


def _check_blocks(camp: CampaignSpec, probs: Problems, kp: str):
    from . import registry
    for j, b in enumerate(camp.blocks):
        if registry.lookup(registry.BLOCKS, b.block) is None:
            names = sorted(registry.BLOCKS)
            probs.add(b.loc.line, f"{kp}.blocks[{j}].block",
                      f"unknown block '{b.block}' (valid: {valid_list(names)}){closest(b.block, names)}"
                      + registry.import_errors_text())
            continue
        cls = registry.BLOCKS[b.block]
        keys = getattr(cls, "settings_keys", None)
        if not isinstance(b.settings, dict):
            probs.add(b.loc.line, f"{kp}.blocks[{j}].settings", "expected a mapping")
            continue
        if keys is not None:
            for k in b.settings:
                if k not in keys:
                    probs.add(b.setting_lines.get(k, b.loc.line), f"{kp}.blocks[{j}].settings.{k}",
                              f"unknown setting of block '{b.block}' (valid: {valid_list(keys)})"
                              f"{closest(k, keys)}")
        for k in getattr(cls, "required_settings", ()):
            if k not in b.settings:
                probs.add(b.loc.line, f"{kp}.blocks[{j}].settings.{k}",
                          f"block '{b.block}' needs setting '{k}'")


def _load_set(name, node, base: Path, probs: Problems, kp: str) -> SetSpec:
    members = _get_plain(node, "members")
    tfile = _get_plain(node, "table")
    key = _get_plain(node, "key", "name")
    table = None
    tpath = None
    if tfile is not None:
        tpath = (base / tfile).resolve()
        if not tpath.is_file():
            probs.add(get(node, "table"), f"{kp}.table", f"file not found: {tfile} "
                                                         f"(relative to {base})")
        else:
            try:
                cols = read_csv_columns(tpath)
            except (OSError, ValueError) as e:
                probs.add(get(node, "table"), f"{kp}.table", str(e))
                cols = None
            if cols is not None:
                if key not in cols:
                    probs.add(get(node, "key") or get(node, "table"), f"{kp}.key",
                              f"table has no column '{key}' (valid: {valid_list(cols)})"
                              f"{closest(key, cols)}")
                else:
                    names = cols[key]
                    if members is None:
                        members = list(names)
                    missing = [m for m in members if m not in names]
                    for m in missing:
                        probs.add(get(node, "members"), f"{kp}.members",
                                  f"'{m}' is not in the table{closest(m, names)}")
                    idx = [names.index(m) for m in members if m in names]
                    table = {c: [v[i] for i in idx] for c, v in cols.items()}
    if members is None:
        probs.add(node, kp, "give members: or table:")
        members = []
    if len(set(members)) != len(members):
        probs.add(node, f"{kp}.members", "member names must be unique")
    return SetSpec(name, [str(m) for m in members], table, tpath, _loc(probs, node))


def _param(node, probs: Problems, kp: str, set_spec: SetSpec | None) -> ParamValue:
    loc = _loc(probs, node)
    if isinstance(node, yaml.ScalarNode):
        return ParamValue(value=float(plain(node)), loc=loc)
    col = _get_plain(node, "column")
    where = _get_plain(node, "where")
    pv = ParamValue(column=col, scale=float(_get_plain(node, "scale", 1.0)), where=where, loc=loc)
    if set_spec is None:
        probs.add(node, kp, "a column value needs the unit to have for_each: <set>")
        return pv
    if set_spec.table is None:
        probs.add(node, kp, f"set '{set_spec.name}' has no table: to take column '{col}' from")
        return pv
    for c, k in ((col, "column"), (where, "where")):
        if c is None:
            continue
        if c not in set_spec.table:
            probs.add(get(node, k), f"{kp}.{k}", f"table {set_spec.table_file.name} has no column "
                      f"'{c}' (valid: {valid_list(set_spec.table)}){closest(c, set_spec.table)}")
            continue
        conv = to_float if k == "column" else to_bool
        for m, v in zip(set_spec.members, set_spec.table[c]):
            try:
                conv(v)
            except ValueError:
                probs.add(get(node, k), f"{kp}.{k}",
                          f"column '{c}' value {v!r} (member {m}) is not a "
                          f"{'number' if k == 'column' else 'boolean'}")
                break
    return pv


def _load_unit(name, node, base: Path, sets, probs: Problems, kp: str) -> UnitSpec:
    fe = _get_plain(node, "for_each")
    set_spec = None
    if fe is not None:
        if fe not in sets:
            probs.add(get(node, "for_each"), f"{kp}.for_each",
                      f"no set '{fe}' (valid: {valid_list(sets)}){closest(fe, sets)}")
        else:
            set_spec = sets[fe]
    u = UnitSpec(name=name, loc=_loc(probs, node), rate=as_fraction(get(node, "rate")),
                 builtin=_get_plain(node, "builtin"), python=_get_plain(node, "python"),
                 fmi_version=_get_plain(node, "fmi_version", 2), for_each=fe,
                 settings=_get_plain(node, "settings", {}) or {},
                 port_map=_get_plain(node, "port_map"),
                 kind=_get_plain(node, "kind", "co_simulation"),
                 isolate=bool(_get_plain(node, "isolate", False)),
                 timeout_s=_get_plain(node, "timeout_s"),
                 startup_timeout_s=_get_plain(node, "startup_timeout_s"),
                 noise=_get_plain(node, "noise"), noise_key=f"{kp}.noise")
    if get(node, "noise") is not None:
        u.noise_loc = _loc(probs, get(node, "noise"))
    if get(node, "port_map") is not None:
        pm_node = get(node, "port_map")
        u.port_map_loc = _loc(probs, pm_node)
        if isinstance(pm_node, yaml.MappingNode):
            u.port_map_lines = {str(plain(k)): line_of(v) for k, v in pm_node.value}
    f = _get_plain(node, "fmu")
    if f is not None:
        u.fmu = (base / f).resolve()
        if not u.fmu.is_file():
            probs.add(get(node, "fmu"), f"{kp}.fmu", f"file not found: {f} (relative to {base})")
    if u.builtin is not None:
        try:
            from fmus.build import BUILTIN_MODELS
        except ImportError:
            BUILTIN_MODELS = None
        if BUILTIN_MODELS is not None and u.builtin not in BUILTIN_MODELS:
            probs.add(get(node, "builtin"), f"{kp}.builtin",
                      f"unknown built-in '{u.builtin}' (valid: {valid_list(BUILTIN_MODELS)})"
                      f"{closest(u.builtin, BUILTIN_MODELS)}")
    elif get(node, "fmi_version") is not None:
        probs.add(get(node, "fmi_version"), f"{kp}.fmi_version",
                  "only for builtin: units (an fmu: file declares its own version)")
    if u.python is not None and not isinstance(u.settings, dict):
        probs.add(get(node, "settings"), f"{kp}.settings", "expected a mapping of keyword arguments")
    if u.python is not None and not re.match(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$", u.python):
        probs.add(get(node, "python"), f"{kp}.python", f"'{u.python}' is not 'package.module:Class'")
    for what in ("parameters", "inputs"):
        for pname, knode, pnode in items(get(node, what)):
            getattr(u, what)[pname] = _param(pnode, probs, f"{kp}.{what}.{pname}", set_spec)
    return u


def _load_source(name, node, base: Path, sets, probs: Problems, kp: str) -> SourceSpec:
    fe = _get_plain(node, "for_each")
    if fe is not None and fe not in sets:
        probs.add(get(node, "for_each"), f"{kp}.for_each",
                  f"no set '{fe}' (valid: {valid_list(sets)}){closest(fe, sets)}")
        fe_members = None
    else:
        fe_members = sets[fe].members if fe is not None else None
    ports = _get_plain(node, "ports")
    s = SourceSpec(name, _loc(probs, node), as_fraction(get(node, "rate")), None, fe,
                   dict(ports or {}), _get_plain(node, "time_column"))
    fname = _get_plain(node, "file")
    if fname is None:
        if not ports:
            probs.add(node, f"{kp}.ports", "a source without file: must list its ports")
        return s
    s.file = (base / fname).resolve()
    if not s.file.is_file():
        probs.add(get(node, "file"), f"{kp}.file", f"file not found: {fname} (relative to {base})")
        return s
    try:
        cols = _read_data(s.file)
    except Exception as e:  # noqa: BLE001 - any unreadable file is a scenario problem
        probs.add(get(node, "file"), f"{kp}.file", f"cannot read {fname}: {e}")
        return s
    tcol = s.time_column
    if tcol is not None and tcol not in cols:
        probs.add(get(node, "time_column"), f"{kp}.time_column",
                  f"{fname} has no column '{tcol}' (valid: {valid_list(cols)}){closest(tcol, cols)}")
        return s
    if not s.ports:
        if fe is not None:
            probs.add(node, f"{kp}.ports", "a for_each source must map its ports to columns "
                                           "(e.g. ports: {theta_c: '{member}'})")
            return s
        s.ports = {c: c for c in cols if c != tcol}
    data = {}
    pnode = get(node, "ports")
    for port, tmpl in s.ports.items():
        where = get(pnode, port) if pnode is not None else node
        if fe_members is not None and "{member}" in tmpl:
            names = [tmpl.replace("{member}", m) for m in fe_members]
            missing = [n for n in names if n not in cols]
            if missing:
                probs.add(where, f"{kp}.ports.{port}",
                          f"{fname} lacks column{'s' if len(missing) > 1 else ''} "
                          f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
                          f"{closest(missing[0], cols)}")
                continue
            arr = np.column_stack([np.asarray(cols[n], float).reshape(-1) for n in names])
        else:
            if tmpl not in cols:
                probs.add(where, f"{kp}.ports.{port}", f"{fname} has no column '{tmpl}' "
                          f"(valid: {valid_list(cols)}){closest(tmpl, cols)}")
                continue
            arr = np.asarray(cols[tmpl], float)
            if fe_members is not None:
                if arr.ndim != 2 or arr.shape[1] != len(fe_members):
                    probs.add(where, f"{kp}.ports.{port}", f"column '{tmpl}' must be a 2-D array "
                              f"with one column per member of '{fe}' ({len(fe_members)}), or use "
                              f"'{{member}}' in the column name")
                    continue
        if not np.all(np.isfinite(arr)):
            probs.add(where, f"{kp}.ports.{port}", f"{fname}: non-finite values in '{tmpl}'")
            continue
        data[port] = arr
    if tcol is not None and data:
        t = np.asarray(cols[tcol], float).reshape(-1)
        if np.any(np.diff(t) <= 0):
            probs.add(get(node, "time_column"), f"{kp}.time_column", f"{fname}: time must increase")
            return s
        n = int(np.floor(t[-1] * float(s.rate) + 1e-9)) + 1
        grid = np.arange(n) / float(s.rate)
        data = {p: (np.interp(grid, t, a) if a.ndim == 1 else
                    np.column_stack([np.interp(grid, t, a[:, j]) for j in range(a.shape[1])]))
                for p, a in data.items()}
    s.data = data
    return s


def _read_data(path: Path) -> dict[str, np.ndarray]:
    if path.suffix.lower() == ".npz":
        with np.load(path) as z:
            return {k: np.asarray(z[k], float) for k in z.files}
    return {k: np.asarray(v, float) for k, v in read_csv_columns(path).items()}


def _load_connection(node, probs: Problems, kp: str) -> ConnectionSpec | None:
    loc = _loc(probs, node)
    if isinstance(node, yaml.ScalarNode):
        text = str(plain(node))
        parts = text.split("->")
        if len(parts) != 2:
            probs.add(node, kp, f"'{text}' is not 'unit.port -> unit.port'")
            return None
        a, b = parse_endpoint(parts[0]), parse_endpoint(parts[1])
        opts = {}
    else:
        a, b = parse_endpoint(_get_plain(node, "from")), parse_endpoint(_get_plain(node, "to"))
        opts = {k: _get_plain(node, k) for k in ("gain", "offset", "delay", "unit_check")
                if get(node, k) is not None}
        text = f"{_get_plain(node, 'from')} -> {_get_plain(node, 'to')}"
    if a is None or b is None:
        probs.add(node, kp, f"'{text}': endpoints are 'unit.port' or 'unit[member].port'")
        return None
    return ConnectionSpec(a, b, loc, float(opts.get("gain", 1.0)), float(opts.get("offset", 0.0)),
                          int(opts.get("delay", 0)), bool(opts.get("unit_check", True)))


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m orchestrator.scenario")
    ap.add_argument("--schema", action="store_true", help="print the JSON Schema")
    ap.add_argument("scenario", nargs="?")
    a = ap.parse_args(argv)
    if a.schema:
        print(json.dumps(json_schema(), indent=2))
        return 0
    if a.scenario:
        try:
            load_scenario(a.scenario)
        except ScenarioError as e:
            print(e, file=sys.stderr)
            return 2
        print(f"{a.scenario}: ok")
        return 0
    ap.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
