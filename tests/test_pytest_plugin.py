"""The pytest plugin (orchestrator/pytest_plugin.py), as a user meets it: plain
``pytest`` in a fresh directory outside the repository, through subprocess,
with the plugin active through its entry point."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from orchestrator.pytest_plugin import RUNS_LOG

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "scenarios" / "demo_joint.yaml"

EXPECT = """
expect:
  best_error: {below: 0.05}     # summary.json key, SI units
  n_trials: {at_most: 8}
  stopped_because: max-trials
"""


def pytest_in(d: Path, *args, timeout=300):
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider",
                           "-o", "addopts=", *map(str, args)],
                          cwd=d, capture_output=True, text=True, timeout=timeout)


def demo_dir(tmp_path: Path, name="test_demo.yaml", expect=EXPECT, edit=None) -> Path:
    """A directory with the demo joint scenario (and its data) plus ``expect``."""
    d = tmp_path / "user"
    d.mkdir(exist_ok=True)
    if not (d / "demo").exists():
        shutil.copytree(DEMO.parent / "demo", d / "demo")
    text = DEMO.read_text()
    if edit:
        text = edit(text)
    (d / name).write_text(text + expect)
    return d


def runs_made(root: Path) -> list[str]:
    return (root / RUNS_LOG).read_text().splitlines()


def test_the_issue_example_passes_and_a_tight_bound_fails_naming_key_value_bound(tmp_path):
    d = demo_dir(tmp_path)
    keep = tmp_path / "keep"
    r = pytest_in(d, "-v", "--cosim-keep-runs", keep)
    assert r.returncode == 0, r.stdout + r.stderr
    for key in ("best_error", "n_trials", "stopped_because"):
        assert f"test_demo.yaml::{key} PASSED" in r.stdout
    (run,) = [p for p in keep.iterdir() if p.is_dir()]
    best = json.loads((run / "summary.json").read_text())["best_error"]
    assert len(runs_made(keep)) == 1          # three items, one run

    demo_dir(tmp_path, expect=EXPECT.replace("below: 0.05", "below: 0.001"))
    r = pytest_in(d, "--cosim-keep-runs", keep)
    assert r.returncode == 1, r.stdout          # pytest's "tests failed"
    assert "1 failed, 2 passed" in r.stdout
    # the value (as summary.json has it), the bound, the line that set it, the run
    assert f"best_error = {best:.6g}" in r.stdout
    assert "best_error < 0.001" in r.stdout
    line = (d / "test_demo.yaml").read_text().splitlines().index(
        "  best_error: {below: 0.001}     # summary.json key, SI units") + 1
    assert f"test_demo.yaml:{line}: expect.best_error" in r.stdout
    assert f"run directory (kept): {run}" in r.stdout
    # a new session runs the scenario again (never reuses an older session's run)
    assert len(runs_made(keep)) == 2


def test_collection_selection_and_switching_off(tmp_path):
    d = demo_dir(tmp_path)
    (d / "test_plain.yaml").write_text(DEMO.read_text())              # no expect: not an item
    (d / "other.yaml").write_text(DEMO.read_text() + EXPECT)           # name does not match
    demo_dir(tmp_path, name="worn.scenario.yaml",
             expect="expect:\n  n_trials: {at_least: 2}\n")
    r = pytest_in(d, "--collect-only", "-q")
    items = sorted(line for line in r.stdout.splitlines() if "::" in line)
    assert items == ["test_demo.yaml::best_error", "test_demo.yaml::n_trials",
                     "test_demo.yaml::stopped_because", "worn.scenario.yaml::n_trials"]
    r = pytest_in(d, "--collect-only", "-q", "-k", "n_trials")
    assert sum("::" in line for line in r.stdout.splitlines()) == 2
    r = pytest_in(d, "--collect-only", "-q", "-k", "demo_joint and best")  # the scenario's name
    assert [line for line in r.stdout.splitlines() if "::" in line] == \
        ["test_demo.yaml::best_error"]
    r = pytest_in(d, "--collect-only", "-q", "-o", "cosim_scenario_patterns=other.yaml")
    assert sum("other.yaml::" in line for line in r.stdout.splitlines()) == 3
    r = pytest_in(d, "-q", "-p", "no:ilc_cosim")
    assert r.returncode == 5 and "no tests ran" in r.stdout


@pytest.mark.parametrize("expect, line, key, says", [
    ("expect:\n  best_error: {belw: 0.05}\n", 2, "expect.best_error.belw",
     "did you mean 'below'"),
    ("expect:\n  n_trials: {at_most: eight}\n", 2, "expect.n_trials.at_most",
     "expected a finite number"),
    ("expect:\n  n_trials: {at_most: 8}\n  per_joint: {at_least: 2, share: 1.5}\n", 3,
     "expect.per_joint.share", "fraction in (0, 1]"),
    ("expect:\n  best error: {below: 1}\n", 2, "expect.best error", "key path"),
    ("expect:\n  best_error: {share: 0.5}\n", 2, "expect.best_error", "give at least one of"),
    ("expect: [best_error]\n", 1, "expect", "mapping of key paths"),
], ids=["unknown-comparator", "non-number", "share", "bad-path", "no-bound", "not-a-map"])
def test_a_bad_expect_section_is_a_collection_error_with_file_line_key(
        tmp_path, expect, line, key, says):
    d = demo_dir(tmp_path, expect="")
    n = len((d / "test_demo.yaml").read_text().splitlines())
    (d / "test_demo.yaml").write_text((d / "test_demo.yaml").read_text() + expect)
    r = pytest_in(d, "-q")
    assert r.returncode == 2, r.stdout               # pytest: errors during collection
    assert f"test_demo.yaml:{n + line}: {key}:" in r.stdout and says in r.stdout, r.stdout
    assert not (tmp_path / "keep").exists()


def test_a_bad_scenario_is_a_collection_error_too(tmp_path):
    d = demo_dir(tmp_path, edit=lambda t: t.replace("max_trials: 8", "max_trial: 8"))
    r = pytest_in(d, "-q")
    assert r.returncode == 2
    assert "campaign.max_trial: unknown key" in r.stdout and "did you mean 'max_trials'" in r.stdout


def test_an_unknown_summary_key_fails_listing_the_keys_that_exist(tmp_path):
    d = demo_dir(tmp_path, expect="expect:\n  best_eror: {below: 1}\n  trials.-1.error: "
                                  "{below: 1}\n  trials.error: {below: 0.05, share: 0.5}\n")
    r = pytest_in(d, "-q")
    assert r.returncode == 1
    assert "1 failed, 2 passed" in r.stdout
    assert "no key 'best_eror'" in r.stdout and "did you mean 'best_error'" in r.stdout


def test_a_failed_run_fails_every_item_but_those_on_the_failure(tmp_path):
    d = tmp_path / "user"
    d.mkdir()
    (d / "test_fail.yaml").write_text(textwrap.dedent("""
        name: failing
        duration_s: 1
        units:
          bad: {python: "orchestrator.units.mock:FailAt", rate: 10, parameters: {t_fail: 0.5},
                inputs: {u: 1.0}}
        record:
          r: {rate: 10, signals: [bad.y]}
        campaign: {max_trials: 2}
        expect:
          stopped_because: failed
          n_trials: {at_most: 2}
        """))
    r = pytest_in(d, "-v")
    assert r.returncode == 1
    assert "test_fail.yaml::stopped_because PASSED" in r.stdout
    assert "test_fail.yaml::n_trials FAILED" in r.stdout
    assert "the run failed (" in r.stdout and "deliberate failure" in r.stdout


def test_an_expect_section_in_a_base_file_is_collected_with_its_own_lines(tmp_path):
    """test_worn.yaml has no expect: of its own; its base (demo + EXPECT, a bound too
    tight) has. The items are test_worn.yaml's, run on the composed scenario (its own
    name), and a failure names the base file's line that set the bound."""
    d = demo_dir(tmp_path, name="base.yaml", expect=EXPECT.replace("below: 0.05", "below: 0.001"))
    (d / "test_worn.yaml").write_text("base: base.yaml\nname: worn\n")
    keep = tmp_path / "keep"
    r = pytest_in(d, "-v", "--cosim-keep-runs", keep, timeout=900)
    assert r.returncode == 1, r.stdout + r.stderr
    for key, outcome in (("best_error", "FAILED"), ("n_trials", "PASSED"),
                         ("stopped_because", "PASSED")):
        assert f"test_worn.yaml::{key} {outcome}" in r.stdout, r.stdout
    line = (d / "base.yaml").read_text().splitlines().index(
        "  best_error: {below: 0.001}     # summary.json key, SI units") + 1
    assert f"base.yaml:{line}: expect.best_error" in r.stdout, r.stdout
    (run,) = [p for p in keep.iterdir() if p.is_dir()]
    man = json.loads((run / "manifest.json").read_text())
    assert man["scenario"] == "worn"                     # the derived file's run, not the base's
    assert Path(man["scenario_file"]).name == "test_worn.yaml"


def test_one_run_per_scenario_under_xdist(tmp_path):
    pytest.importorskip("xdist", reason="pytest-xdist is in the test extra")
    d = demo_dir(tmp_path)
    demo_dir(tmp_path, name="test_other.yaml",
             expect="expect:\n  n_trials: {equals: 8}\n  best_trial: {at_least: 1}\n"
                    "  trials.error: {below: 0.08}\n")
    keep = tmp_path / "keep"
    r = pytest_in(d, "-n", "2", "--cosim-keep-runs", keep, "-q")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "6 passed" in r.stdout
    made = runs_made(keep)
    assert sorted(Path(line.split()[2]).name for line in made) == \
        ["test_demo.yaml", "test_other.yaml"]
    assert len({line.split()[0] for line in made}) == 1      # one session id on both workers


def test_fixtures_builtin_fmu_and_fmu_fit(tmp_path):
    d = tmp_path / "user"
    d.mkdir()
    shutil.copytree(DEMO.parent / "demo", d / "demo")
    (d / "demo_joint.yaml").write_text(DEMO.read_text())
    (d / "test_supplier.py").write_text(textwrap.dedent("""
        import json
        import zipfile

        def test_run_fixture_gives_the_api_results(cosim_run):
            run = cosim_run("demo_joint.yaml")
            summary = json.loads((run.path / "summary.json").read_text())
            assert [t["error"] for t in summary["trials"]] == list(run.metrics)
            th = run.trial(0).signal("joint.theta")
            assert th.unit == "rad" and th.data.shape == th.time.shape

        def test_builtin_fmu_path(cosim_builtin_fmu):
            p = cosim_builtin_fmu("HydraulicJoint", fmi_version=3)
            assert "modelDescription.xml" in zipfile.ZipFile(p).namelist()

        def test_the_builtin_fits_its_own_role(cosim_builtin_fmu, cosim_fmu_fit):
            fit = cosim_fmu_fit(cosim_builtin_fmu("HydraulicJoint"), against="HydraulicJoint")
            assert fit.ok, fit.problems
            assert fit.inputs["valve_cmd"] == "1" and fit.outputs["theta"] == "rad"

        def test_a_valve_controller_does_not_fit_a_joint(cosim_builtin_fmu, cosim_fmu_fit):
            fit = cosim_fmu_fit(cosim_builtin_fmu("ValveController"), against="HydraulicJoint",
                                probe=False)
            assert not fit.ok
            assert any(p["where"].endswith("valve_cmd") for p in fit.errors), fit.problems
        """))
    r = pytest_in(d, "-q")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 passed" in r.stdout


def test_a_sweep_scenario_runs_on_the_sweep_engine_and_shares_are_over_variants(tmp_path):
    sweep = ("sweep:\n  grid:\n    units.valve.parameters.K_theta: [1.5, 6.0]\n"
             "expect:\n  variants.status: done\n"
             "  variants.n_trials: {equals: 8}\n"
             "  variants.best_error: {below: 0.01, share: 0.5}\n")
    d = demo_dir(tmp_path, expect=sweep)
    keep = tmp_path / "keep"
    r = pytest_in(d, "-q", "--cosim-keep-runs", keep)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "3 passed" in r.stdout
    (run,) = [p for p in keep.iterdir() if p.is_dir()]
    data = json.loads((run / "sweep.json").read_text())
    best = sorted(v["metrics"]["best_error"] for v in data["variants"])
    # the worn gain (1.5) ends at 0.0186 rad as in the demo, the nominal elbow
    # gain (6.0) at 0.0022: exactly one of two variants is below the bound
    assert len(best) == 2 and best[0] < 0.01 < best[1], best
