"""A scenario's ``expect:`` section: what a finished run must satisfy.

Each entry names a value of the run directory by a dotted key path and a
bound on it::

    expect:
      best_error: {below: 0.05}            # summary.json key (SI: rad for eq. (3))
      n_trials: {at_most: 8}
      stopped_because: max-trials          # a scalar: equality
      per_joint_error_reduction: {at_least: 1.5, share: 0.9}   # 90 % of the members
      trials.-1.error: {below: 0.01}       # an index into a list (-1: the last)
      wear_from_model.best_error: {below: 1.0e-3}   # a stage of a study

Key paths are resolved in the run directory's own files: a campaign's
``summary.json``; for a study (``study.json``) the first part names a stage,
the rest a key of that stage's summary (keys of ``study.json`` itself are
reachable too); for a sweep (``sweep.json``) ``variants.<metric>`` is the list
of that metric over the variants (``variants.wear.best_error`` for a stage's). A path through a list of mappings maps over
the list (``trials.error`` is every trial's error). A bound on a list holds
when at least ``share`` (default 1: all) of its members satisfy it.

The section is validated with the rest of the scenario (:data:`EXPECT_SPEC`:
file, line and key in every message); whether a key exists can only be known
from the run, so an unknown key fails its expectation naming the keys that
exist there.

>>> import yaml
>>> from orchestrator.scenario.spec import Problems
>>> node = yaml.compose("expect:\\n  best_error: {below: 0.05}\\n  n_trials: {at_most: 8}")
>>> exps = parse_expectations(node.value[0][1], "s.yaml", Problems("s.yaml"))
>>> [str(e) for e in exps]
['best_error < 0.05', 'n_trials <= 8']
>>> exps[0].check({"best_error": 0.031}).passed
True
"""
from __future__ import annotations

import json
import math
import operator
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

from .spec import Problems, Spec, closest, join, line_of, plain, valid_list
from .types import place

#: comparator key -> (test, symbol); ``equals`` is equality (numbers: exact)
COMPARATORS = {
    "below": (operator.lt, "<"),
    "above": (operator.gt, ">"),
    "at_most": (operator.le, "<="),
    "at_least": (operator.ge, ">="),
    "equals": (operator.eq, "=="),
}
_KEYS = (*COMPARATORS, "share")
_PATH = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.(-?[0-9]+|[A-Za-z_][A-Za-z0-9_]*))*$")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class ExpectSpec(Spec):
    """The ``expect:`` mapping: key path -> scalar or {comparator: bound, share: f}."""

    def check(self, node, path, probs):
        if not isinstance(node, yaml.MappingNode):
            probs.add(node, path, "expected a mapping of key paths to bounds, e.g. "
                                  "'best_error: {below: 0.05}'")
            return
        seen = set()
        for k, v in node.value:
            key = str(plain(k))
            kp = join(path, key)
            if key in seen:
                probs.add(k, kp, "given twice")
            seen.add(key)
            if not _PATH.match(key):
                probs.add(k, kp, "a key path is names and list indices joined by '.' "
                                 "(e.g. best_error, trials.-1.error, wear_from_model.n_trials)")
            if isinstance(v, yaml.ScalarNode):
                if plain(v) is None:
                    probs.add(v, kp, "expected a value or a bound such as {below: 0.05}")
                continue
            if not isinstance(v, yaml.MappingNode):
                probs.add(v, kp, f"expected a value or a mapping with keys: {valid_list(_KEYS)}")
                continue
            given, unknown, names = [], False, set()
            for ck, cv in v.value:
                name = str(plain(ck))
                ckp = join(kp, name)
                if name in names:
                    probs.add(ck, ckp, "given twice")
                names.add(name)
                if name not in _KEYS:
                    probs.add(ck, ckp, f"unknown key (valid: {valid_list(_KEYS)})"
                                       + closest(name, _KEYS))
                    unknown = True
                    continue
                value = plain(cv) if isinstance(cv, yaml.ScalarNode) else None
                if name == "share":
                    if not _is_number(value) or not 0 < value <= 1:
                        probs.add(cv, ckp, f"expected a fraction in (0, 1], got {value!r}")
                    continue
                given.append(name)
                if name == "equals":
                    if value is None:
                        probs.add(cv, ckp, "expected a number, string or boolean")
                elif not _is_number(value) or not math.isfinite(value):
                    probs.add(cv, ckp, f"expected a finite number, got {value!r}")
            if not given and not unknown:
                probs.add(v, kp, f"give at least one of: {valid_list(COMPARATORS)}")

    def schema(self):
        bound = {"type": "object", "additionalProperties": False, "minProperties": 1,
                 "properties": {**{c: {"type": "number"} for c in COMPARATORS if c != "equals"},
                                "equals": {"type": ["number", "string", "boolean"]},
                                "share": {"type": "number", "exclusiveMinimum": 0,
                                          "maximum": 1}}}
        return {"type": "object",
                "additionalProperties": {"anyOf": [{"type": ["number", "string", "boolean"]},
                                                   bound]},
                "propertyNames": {"pattern": _PATH.pattern},
                "description": "what a finished run must satisfy (the pytest plugin's test "
                               "items): key path of summary.json -> value or bound"}


EXPECT_SPEC = ExpectSpec()


@dataclass(frozen=True)
class Outcome:
    """The result of checking one expectation against a run."""
    passed: bool
    value: object
    message: str


@dataclass(frozen=True)
class Expectation:
    """One bound on one value of a run directory.

    Attributes
    ----------
    key : str
        Dotted key path (see the module docstring).
    bounds : tuple of (str, object)
        ``(comparator, bound)`` pairs, all of which must hold; bounds in SI.
    share : float
        For a list value: the fraction of its members that must pass.
    file, line : str, int
        Where the expectation is written (for failure messages).
    """
    key: str
    bounds: tuple
    share: float
    file: str
    line: int

    def __str__(self):
        text = " and ".join(f"{self.key} {COMPARATORS[c][1]} {_fmt(b)}" for c, b in self.bounds)
        return text + (f" for {self.share:.0%} of the members" if self.share < 1 else "")

    @property
    def where(self) -> str:
        return f"{place(self.file, self.line)}: expect.{self.key}"   # a base file's line too

    def check(self, data) -> Outcome:
        """Check against ``data`` (a summary mapping, or a :class:`RunData`)."""
        try:
            value = lookup(data, self.key)
        except KeyError as e:
            return Outcome(False, None, str(e.args[0]))
        members = value if isinstance(value, list) else [value]
        if not members:
            return Outcome(False, value, f"{self.key} is an empty list")
        good = [m for m in members if self._holds(m)]
        if isinstance(value, list):
            ok = len(good) >= self.share * len(members) - 1e-12
            bad = [i for i, m in enumerate(members) if not self._holds(m)]
            msg = (f"{len(good)} of {len(members)} members satisfy {self}"
                   + (f"; failing members (index: value): "
                      + ", ".join(f"{i}: {_fmt(members[i])}" for i in bad[:10])
                      + (", ..." if len(bad) > 10 else "") if bad else ""))
            return Outcome(ok, value, msg)
        ok = bool(good)
        return Outcome(ok, value, f"{self.key} = {_fmt(value)}: "
                                  + ("satisfies" if ok else "does not satisfy") + f" {self}")

    def _holds(self, v) -> bool:
        for c, b in self.bounds:
            if c != "equals" and not _is_number(v):
                return False
            if c != "equals" and (isinstance(v, float) and math.isnan(v)):
                return False
            if not COMPARATORS[c][0](v, b):
                return False
        return True


def _fmt(v) -> str:
    if _is_number(v):
        return f"{v:.6g}"
    return repr(v) if isinstance(v, str) else str(v)


def parse_expectations(node, file: str, probs: Problems) -> list[Expectation]:
    """The expectations of an ``expect:`` node (problems go to ``probs``)."""
    EXPECT_SPEC.check(node, "expect", probs)
    if probs or not isinstance(node, yaml.MappingNode):
        return []
    out = []
    for k, v in node.value:
        key = str(plain(k))
        if isinstance(v, yaml.ScalarNode):
            out.append(Expectation(key, (("equals", plain(v)),), 1.0, file, line_of(k)))
            continue
        d = plain(v)
        bounds = tuple((c, d[c]) for c in COMPARATORS if c in d)
        out.append(Expectation(key, bounds, float(d.get("share", 1.0)), file, line_of(k)))
    return out


# ---------------------------------------------------------------------------------------
# the values of a run directory


class RunData:
    """The JSON files of a run directory, addressed by key paths (read lazily)."""

    def __init__(self, run_dir):
        self.run_dir = Path(run_dir)
        self._cache: dict[Path, dict] = {}

    def _json(self, name) -> dict | None:
        p = self.run_dir / name
        if p not in self._cache:
            self._cache[p] = json.loads(p.read_text()) if p.is_file() else None
        return self._cache[p]

    def root(self) -> dict:
        """The mapping key paths start from."""
        summary = self._json("summary.json")
        if summary is not None:
            return summary
        sweep = self._json("sweep.json")
        if sweep is not None:
            return _sweep_root(sweep)
        study = self._json("study.json")
        if study is None:
            raise KeyError(f"{self.run_dir}: no summary.json, study.json or sweep.json")
        root = {k: v for k, v in study.items() if k != "stages"}
        for st in study.get("stages", []):
            sub = RunData(self.run_dir / st.get("run_dir", st["name"]))
            try:
                root[st["name"]] = sub.root()
            except KeyError:
                root[st["name"]] = {k: v for k, v in st.items()}
        return root


def _sweep_root(sweep: dict) -> dict:
    """sweep.json with each variant's metrics in place: ``variants`` is a list of
    ``{id, status, message, values, <metric>...}``, a dotted metric name
    (``wear.best_error``, a study stage's) nested, so ``variants.n_trials`` is
    that metric over the variants."""
    variants = []
    for v in sweep.get("variants", []):
        entry = {k: x for k, x in v.items() if k not in ("metrics", "curves", "arrays")}
        for name, x in (v.get("metrics") or {}).items():
            *heads, last = name.split(".")
            node = entry
            for h in heads:
                node = node.setdefault(h, {})
            node[last] = x
        variants.append(entry)
    return {**{k: x for k, x in sweep.items() if k != "variants"}, "variants": variants}


def lookup(data, key: str):
    """The value at dotted ``key`` in ``data`` (mapping or :class:`RunData`).

    Raises KeyError with a message naming the missing part and what exists.

    >>> lookup({"trials": [{"error": 2.0}, {"error": 1.0}]}, "trials.-1.error")
    1.0
    >>> lookup({"trials": [{"error": 2.0}, {"error": 1.0}]}, "trials.error")
    [2.0, 1.0]
    """
    node = data.root() if isinstance(data, RunData) else data
    done = ""
    for part in key.split("."):
        node = _step(node, part, done or "the run's summary")
        done = f"{done}.{part}" if done else part
    return node


def _step(node, part: str, where: str):
    if isinstance(node, dict):
        if part in node:
            return node[part]
        raise KeyError(f"no key {part!r} in {where} (valid: {valid_list(node)})"
                       + closest(part, node))
    if isinstance(node, list):
        if re.fullmatch(r"-?[0-9]+", part):
            i = int(part)
            if -len(node) <= i < len(node):
                return node[i]
            raise KeyError(f"index {i} out of range in {where} (a list of {len(node)})")
        return [_step(m, part, f"{where}[{i}]") for i, m in enumerate(node)]
    raise KeyError(f"{where} is a {type(node).__name__}, it has no key {part!r}")
