"""pytest plugin: a scenario's ``expect:`` section as test items.

Active wherever ilc-cosim is installed (entry point ``pytest11``:
``ilc_cosim``); ``pytest -p no:ilc_cosim`` turns it off.

- Scenario files matching ``cosim_scenario_patterns`` (ini option; default
  ``test_*.yaml *.scenario.yaml``) that have a top-level ``expect:`` section,
  their own or their ``base:`` file's (the file composed as ``cosim`` reads it),
  are collected; each expectation is one item, named after its key path (the
  scenario's name is a keyword, so ``-k demo_joint`` and ``-k best_error``
  select). A bad scenario or ``expect:`` section is a collection error naming
  file, line and key.
- Each scenario runs once per test session, however many items it has and
  however they are spread over pytest-xdist workers: the run directory is
  shared between workers and guarded by a file lock, the first worker runs
  it, the others read it. Runs go under pytest's temporary directory, or
  ``--cosim-keep-runs DIR``.
- A failing item prints the value, the bound, the line that set it and the
  run directory. If the run itself failed (an FMU error, a failing block,
  bad input found late), every item fails with the run's message, except
  items on ``status`` or ``stopped_because``, which test the failure itself.
- Fixtures: :func:`cosim_run` (run a scenario, get the Python
  API's results), :func:`cosim_builtin_fmu` (a built-in FMU's path),
  :func:`cosim_fmu_fit` (a vendor FMU's check report as data).

Import cost matters (pytest imports this module in every session wherever
the package is installed): the orchestrator is imported only when a scenario
item or fixture is used.
"""
from __future__ import annotations

import fnmatch
import json
import os
import re
import shutil
import uuid
from hashlib import sha256
from pathlib import Path

import pytest

DEFAULT_PATTERNS = ["test_*.yaml", "*.scenario.yaml"]
#: a file is read as a scenario only if it may have an ``expect:`` section: its own, or
#: one in its ``base:`` (seen once composed, as the CLI loads it)
_MAY_EXPECT = re.compile(r"^(expect|base)\s*:", re.MULTILINE)
_STATUS_KEYS = ("status", "stopped_because")
_RESULT = ".cosim-result.json"
RUNS_LOG = "cosim-runs.log"


def pytest_addoption(parser):
    group = parser.getgroup("ilc_cosim", "ilc-cosim scenario expectations")
    group.addoption("--cosim-keep-runs", metavar="DIR", default=None,
                    help="write the scenario runs of expect: items under DIR and keep them "
                         "(default: pytest's temporary directory)")
    parser.addini("cosim_scenario_patterns", type="args", default=DEFAULT_PATTERNS,
                  help="file name patterns of scenario files collected for their expect: "
                       "section (default: test_*.yaml *.scenario.yaml)")


def pytest_configure(config):
    worker = getattr(config, "workerinput", None)
    # one id per test session, the same on every xdist worker: a run made in
    # an earlier session (kept with --cosim-keep-runs) is never reused
    config._cosim_session = worker["testrunuid"] if worker else uuid.uuid4().hex


def pytest_collect_file(file_path: Path, parent):
    if file_path.suffix not in (".yaml", ".yml"):
        return None
    patterns = parent.config.getini("cosim_scenario_patterns")
    if not any(fnmatch.fnmatch(file_path.name, p) for p in patterns):
        return None
    try:
        text = file_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    if not _MAY_EXPECT.search(text):
        return None
    return ScenarioFile.from_parent(parent, path=file_path)


class ExpectationFailed(Exception):
    """An expectation that does not hold (the message says why)."""


class ScenarioInvalid(Exception):
    """A scenario file (or its ``expect:`` section) that does not load."""


class ScenarioFile(pytest.File):
    """A scenario file with an ``expect:`` section: one item per expectation."""

    def collect(self):
        from .scenario.expectations import parse_expectations
        from .scenario.load import compose_file, read_scenario
        from .scenario.spec import Problems, get
        from .scenario.types import ScenarioError
        try:
            # the composed tree, as the CLI reads it: an expect: of a base: file counts
            root = compose_file(self.path)[0]
            node = get(root, "expect")
            if node is None:                 # only its base: matched the quick look
                return
            scen = read_scenario(self.path)
        except ScenarioError as e:
            raise ScenarioInvalid("\n".join(e.problems)) from None
        shown = scen_display(self.path)
        probs = Problems(shown)
        exps = parse_expectations(node, shown, probs)
        if probs:
            raise ScenarioInvalid("\n".join(probs.lines()))
        for exp in exps:
            item = ExpectationItem.from_parent(self, name=exp.key, expectation=exp,
                                               scenario_name=scen.name)
            item.extra_keyword_matches.add(scen.name)
            yield item

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, ScenarioInvalid):
            return f"bad scenario for the ilc-cosim plugin:\n{excinfo.value}"
        return super().repr_failure(excinfo)


def scen_display(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


class ExpectationItem(pytest.Item):
    """One expectation of a scenario, checked against its (shared) run."""

    def __init__(self, *, expectation, scenario_name, **kw):
        super().__init__(**kw)
        self.expectation = expectation
        self.scenario_name = scenario_name

    def runtest(self):
        from .scenario.expectations import RunData
        run_dir, result = shared_run(self.config, self.path)
        exp = self.expectation
        head = f"{self.scenario_name}: "
        tail = f"\n  set at: {exp.where}\n  run directory (kept): {run_dir}"
        if result["status"] == "error":
            raise ExpectationFailed(f"{head}the run did not start: {result['message']}{tail}")
        if result["status"] != "ok" and exp.key.split(".")[-1] not in _STATUS_KEYS:
            raise ExpectationFailed(f"{head}the run failed ({result['message']}), so "
                                    f"'{exp}' is not tested{tail}")
        out = exp.check(RunData(run_dir))
        if not out.passed:
            raise ExpectationFailed(f"{head}{out.message}{tail}")

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, ExpectationFailed):
            return str(excinfo.value)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        from .scenario.types import ORIGIN_LINE
        line = self.expectation.line
        # a line of a base file stands for that file's line (in exp.where), not this one's
        return self.path, (line - 1 if line < ORIGIN_LINE else None), f"expect {self.expectation}"


# ---------------------------------------------------------------------------------------
# one run per scenario and session, shared by xdist workers


def runs_root(config) -> Path:
    """Where this session's scenario runs go (shared by all xdist workers)."""
    keep = config.getoption("--cosim-keep-runs")
    if keep:
        root = Path(keep).resolve()
    else:
        base = config._tmp_path_factory.getbasetemp()
        # xdist workers each get basetemp/popen-gwN; their parent is the session's
        root = (base.parent if hasattr(config, "workerinput") else base) / "cosim-runs"
    root.mkdir(parents=True, exist_ok=True)
    return root


def shared_run(config, path: Path) -> tuple[Path, dict]:
    """Run the scenario at ``path`` once per session; its run directory and result.

    The result is ``{"status": "ok" | "failed" | "error", "message": str}``:
    ``failed`` the study ran and failed, ``error`` it did not start (bad
    input found when building the system).
    """
    path = Path(path).resolve()
    tag = sha256(str(path).encode()).hexdigest()[:8]
    root = runs_root(config)
    run_dir = root / f"{path.stem.replace('.', '_')}-{tag}"
    with _locked(root / f".{run_dir.name}.lock"):
        result_file = run_dir / _RESULT
        if result_file.is_file():
            result = json.loads(result_file.read_text())
            if result.get("session") == config._cosim_session:
                return run_dir, result
        if run_dir.exists():
            shutil.rmtree(run_dir)
        result = _run(path, run_dir)
        result["session"] = config._cosim_session
        with open(root / RUNS_LOG, "a") as log:   # one line per run actually made
            log.write(f"{config._cosim_session} {os.getpid()} {path}\n")
        run_dir.mkdir(parents=True, exist_ok=True)
        tmp = result_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(result))
        os.replace(tmp, result_file)
    return run_dir, result


def _run(path: Path, run_dir: Path) -> dict:
    from .api import RunFailed, Scenario
    from .scenario.types import ScenarioError
    from .units.protocol import UnitError
    from .sweeps.expand import load_sweep
    try:
        scen, sweep = load_sweep(path)
        if sweep is not None:       # its variants on the sweep engine's workers
            from .sweeps.dispatch import run_sweep
            r = run_sweep(scen, sweep, run_dir, quiet=True)
            return {"status": "failed" if r.n_failed else "ok",
                    "message": f"{r.n_failed} of {r.n_variants} variants failed"
                    if r.n_failed else ""}
        Scenario.load(path).run(out=run_dir)
    except (ScenarioError, UnitError) as e:
        return {"status": "error", "message": str(e)}
    except RunFailed as e:
        return {"status": "failed", "message": str(e)}
    return {"status": "ok", "message": ""}


class _locked:
    """An exclusive lock on a file, across processes (xdist workers)."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        self._fh = open(self.path, "a+")
        if os.name == "nt":  # pragma: no cover - exercised on Windows runners
            import msvcrt
            msvcrt.locking(self._fh.fileno(), msvcrt.LK_LOCK, 1)
        else:
            import fcntl
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        if os.name != "nt":
            import fcntl
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
        self._fh.close()


# ---------------------------------------------------------------------------------------
# fixtures


@pytest.fixture
def cosim_run(tmp_path):
    """Run a scenario and get its results: the Python API's
    :class:`~orchestrator.api.Run` (one campaign) or :class:`~orchestrator.api.Study`.

    ``cosim_run(path, set={"campaign.max_trials": 3}, out=None)``: ``set`` as
    ``cosim run --set`` (key paths of the scenario file); the run directory defaults to a fresh one
    under ``tmp_path``. A failing run raises :class:`~orchestrator.api.RunFailed`
    (its ``.run`` holds what finished).
    """
    def run(path, set=None, out=None):
        from .api import Scenario
        out = Path(out) if out is not None else tmp_path / f"run-{Path(path).stem}"
        return Scenario.load(path, set=set).run(out=out)
    return run


@pytest.fixture
def cosim_builtin_fmu():
    """Path of a built-in FMU: ``cosim_builtin_fmu("HydraulicJoint", fmi_version=3)``."""
    def get(name: str, fmi_version: int = 2) -> Path:
        from fmus.build import builtin_fmu
        return builtin_fmu(name, fmi_version)
    return get


@pytest.fixture
def cosim_fmu_fit():
    """A vendor FMU's fit against a built-in unit, as data.

    ``cosim_fmu_fit(path, against="HydraulicJoint", port_map=None, rate=1000)``
    returns a :class:`orchestrator.checks.fmu_fit.FmuFit` (``ok``, ``problems`` as
    dicts with where/message/severity/suggestions, ``ports``).
    """
    def fit(path, against: str = "HydraulicJoint", port_map=None, rate=1000, probe=True):
        from .checks.fmu_fit import fit_against_builtin
        return fit_against_builtin(path, against, port_map=port_map, rate=rate, probe=probe)
    return fit
