"""The stage graph of a study and its concurrent run on a real 2-worker Dask LocalCluster.

Modules: orchestrator.campaigns.stage_graph (which stages read which),
orchestrator.sweeps.stages (independent stages at the same time),
orchestrator.campaigns.campaign.run_study (the sequential run, which skips
the dependents of a failed stage). The study is the demo joint (HydraulicJoint
and ValveController FMUs, P-type ILC) with 2 trials per campaign, so the
concurrent run moves real FMU results between worker processes; they are
compared bit for bit with bench/compare_runs.py (every number of every JSON,
HDF5 and npz file; wall times and absolute paths excluded).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.campaigns.campaign import run_study
from orchestrator.campaigns.stage_graph import ancestors, dependents, stage_graph
from orchestrator.checks.validate import load_scenario
from orchestrator.sweeps.stages import run_study_concurrent

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenarios" / "demo_joint.yaml"
TESTS = Path(__file__).resolve().parent

#: a (campaign) and b (campaign, stiffer valve) are independent; after_a reads a
#: (a declared *_from setting), c takes a's best command (tables_from), last is
#: declared without reads (so after every other stage)
GRAPH_STUDY = """
modules: [stage_graph_kinds]
stages:
  - {name: a, kind: campaign}
  - name: b
    kind: campaign
    overrides: {units: {valve: {parameters: {K_theta: 3.0}}}}
  - {name: after_a, kind: graph_test_reads, settings: {result_from: a}}
  - {name: c, kind: campaign, tables_from: [a]}
  - {name: last, kind: graph_test_all}
"""


def demo_study(tmp_path: Path, stages: str, name: str = "study.yaml") -> Path:
    text = DEMO.read_text().replace("file: demo/", f"file: {DEMO.parent}/demo/")
    text = text.replace("max_trials: 8", "max_trials: 2")
    p = tmp_path / name
    p.write_text(text + stages)
    return p


def env() -> dict:
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
            "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}


def test_the_graph_follows_what_each_stage_reads(tmp_path):
    g = stage_graph(load_scenario(demo_study(tmp_path, GRAPH_STUDY)))
    assert g == {"a": [], "b": [], "after_a": ["a"], "c": ["a"],
                 "last": ["a", "b", "after_a", "c"]}
    assert ancestors(g, "last") == ["a", "b", "after_a", "c"]
    assert dependents(g, "a") == ["after_a", "c", "last"] and dependents(g, "b") == ["last"]


def test_the_humanoid_study_graph(tmp_path):
    """The humanoid study's stages: its two campaigns, gamma sweep and noise floor depend
    on the reference stages only, so they may run beside each other; the report on all."""
    g = stage_graph(load_scenario(ROOT / "scenarios" / "humanoid_study.yaml"))
    assert g["identification"] == [] and g["nominal"] == ["choreography"]
    assert g["model_inversion"] == ["nominal", "identification"]     # declared defaults
    assert g["wear_from_manual"] == ["choreography", "nominal"]       # tables_from
    assert g["wear_from_model"] == ["nominal", "model_inversion"]
    assert g["gamma_sweep"] == g["noise_floor"] == ["choreography", "nominal"]
    assert g["report"] == [n for n in g if n != "report"]


@pytest.fixture(scope="module")
def both_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("graph")
    p = demo_study(tmp, GRAPH_STUDY)
    scen = load_scenario(p)
    seq = run_study(scen, tmp / "seq")
    con = run_study_concurrent(scen, tmp / "con", workers=2)
    return tmp, seq, con


def test_concurrent_study_is_bit_identical_to_sequential(both_runs):
    tmp, seq, con = both_runs
    assert seq == con == ("ok", "")
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "compare_runs.py"),
                        str(tmp / "seq"), str(tmp / "con")], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    # the comparison saw the FMU trial files (not two empty trees)
    assert len(list((tmp / "con").glob("*/trials/trial_*.h5"))) == 6        # a, b, c: 2 each


def test_concurrent_study_respects_the_dependency_order(both_runs):
    tmp, _, _ = both_runs
    for run in ("seq", "con"):
        out = json.loads((tmp / run / "after_a" / "outputs.json").read_text())
        assert out["seen_done"] is True and out["visible"] == ["a"]
        last = json.loads((tmp / run / "last" / "outputs.json").read_text())
        assert last["done_before"] == ["a", "b", "after_a", "c"]
        study = json.loads((tmp / run / "study.json").read_text())
        assert [e["name"] for e in study["stages"]] == ["a", "b", "after_a", "c", "last"]
        assert all(e["status"] == "ok" and e["wall_time_s"] > 0 for e in study["stages"])
        assert study["stages"][3]["depends_on"] == ["a"]


#: x and y must run at the same time (each waits for the other to start); y fails
#: while FAIL exists, so z (reads y) is skipped and w (reads x) still runs
FAIL_STUDY = """
modules: [stage_graph_kinds]
stages:
  - {{name: x, kind: graph_test_meet, settings: {{meet: y}}}}
  - {{name: y, kind: graph_test_meet, settings: {{meet: x, fail_while: "{fail}"}}}}
  - {{name: z, kind: graph_test_reads, settings: {{result_from: y}}}}
  - {{name: w, kind: graph_test_reads, settings: {{result_from: x}}}}
"""


def test_a_failing_branch_skips_its_dependents_and_resume_runs_them(tmp_path):
    """Through the CLI, 2 workers: exit 1 naming the failed and the skipped stage, the
    independent branch finished; with the cause removed, --resume runs only y and z."""
    fail = tmp_path / "FAIL"
    fail.write_text("")
    p = demo_study(tmp_path, FAIL_STUDY.format(fail=fail))
    out = tmp_path / "out"
    cosim = [sys.executable, "-m", "orchestrator.cli"]
    r = subprocess.run([*cosim, "run", str(p), "--out", str(out), "--workers", "2"],
                       capture_output=True, text=True, env=env(), timeout=300)
    assert r.returncode == 1, r.stderr
    assert "stage 'y': RuntimeError: failing as asked" in r.stderr
    assert "skipped, as they depend on a failed stage: z" in r.stderr
    study = {e["name"]: e for e in json.loads((out / "study.json").read_text())["stages"]}
    assert [study[n]["status"] for n in "xyzw"] == ["ok", "failed", "skipped", "ok"]
    assert study["z"]["message"] == "depends on stage 'y', which failed"
    assert not (out / "z").exists()
    fail.unlink()
    r = subprocess.run([*cosim, "run", "--resume", str(out), "--workers", "2"],
                       capture_output=True, text=True, env=env(), timeout=300)
    assert r.returncode == 0, r.stderr
    assert "stage wall times: x (done), y " in r.stderr
    study = {e["name"]: e for e in json.loads((out / "study.json").read_text())["stages"]}
    assert [study[n]["status"] for n in "xyzw"] == ["done", "ok", "ok", "done"]
    assert (out / "x" / "runs.txt").read_text() == "run\n"          # not run again
    assert (out / "y" / "runs.txt").read_text() == "run\nrun\n"


def test_sequential_study_skips_only_the_dependents_of_a_failed_stage(tmp_path):
    """One stage after another (no meeting): y fails, z (reads y) is skipped and
    named, w (reads x, after y in the file) still runs."""
    fail = tmp_path / "FAIL"
    fail.write_text("")
    text = FAIL_STUDY.format(fail=fail).replace("meet: y", "wait_s: 0").replace("meet: x, ", "")
    status, message = run_study(load_scenario(demo_study(tmp_path, text)), tmp_path / "out")
    study = {e["name"]: e for e in json.loads((tmp_path / "out/study.json").read_text())["stages"]}
    assert [study[n]["status"] for n in "xyzw"] == ["ok", "failed", "skipped", "ok"]
    assert status == "failed" and message == (
        f"stage 'y': RuntimeError: failing as asked ({fail} exists); "
        f"skipped, as they depend on a failed stage: z")


def test_ctrl_c_keeps_the_finished_stages_and_resume_runs_the_rest(tmp_path):
    """SIGINT to `cosim run --workers 2` while y is held: exit 130, x (finished) kept in
    study.json; --resume runs y only."""
    hold = tmp_path / "HOLD"
    hold.write_text("")
    p = demo_study(tmp_path, f"""
modules: [stage_graph_kinds]
stages:
  - {{name: x, kind: graph_test_meet}}
  - {{name: y, kind: graph_test_meet, settings: {{hold_while: "{hold}"}}}}
""")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(p), "--out",
                             str(out), "--workers", "2"], env=env(), stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                        signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            st = {e["name"]: e["status"] for e in
                  json.loads((out / "study.json").read_text())["stages"]}
        except (OSError, ValueError, KeyError):
            st = {}
        if st.get("x") == "ok" and (out / "y" / "started").is_file():
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert f"cosim run --resume {out}" in err
    study = json.loads((out / "study.json").read_text())
    assert [(e["name"], e["status"]) for e in study["stages"]] == [("x", "ok")]
    hold.unlink()
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--resume", str(out),
                        "--workers", "2"], capture_output=True, text=True, env=env(),
                       timeout=300)
    assert r.returncode == 0, r.stderr
    study = {e["name"]: e["status"] for e in json.loads((out / "study.json").read_text())["stages"]}
    assert study == {"x": "done", "y": "ok"}
    assert (out / "x" / "runs.txt").read_text() == "run\n"
    assert (out / "y" / "runs.txt").read_text() == "run\nrun\n"      # interrupted, then run


#: stage b fails while it builds its system: the ValveController refuses K_theta < 0 in
#: its initialization (a UnitError), or the base file's p_type_ilc block refuses a
#: reference source at another rate than the command's (a ScenarioError naming the
#: base file's line); a is independent of b and finishes
BAD_STAGE = {
    "fmu_parameter": ("overrides: {units: {valve: {parameters: {K_theta: -1.0}}}}",
                      "K_theta = -1 is invalid (must be >= 0)"),
    "block_in_base": ("overrides: {sources: {reference: {rate: 60}}}",
                      "base.yaml:58: campaign.blocks[0] (p_type_ilc): ValueError: p_type_ilc: "
                      "reference and command sources must have the same rate"),
}


@pytest.mark.parametrize("case", sorted(BAD_STAGE))
def test_bad_input_found_in_a_stage_on_a_worker_exits_2_as_without_workers(tmp_path, case):
    """`cosim run --workers 2`: bad input found while a stage builds its system gives exit 2
    and the same message as the sequential run (which stops there); the independent stage
    a is finished and kept (ok in study.json). The block's line is the base file's: the
    stage's scenario is pickled to the worker, with the base file's line as its text."""
    override, fragment = BAD_STAGE[case]
    demo_study(tmp_path, "", name="base.yaml")
    p = tmp_path / "study.yaml"
    p.write_text(f"base: base.yaml\nstages:\n  - {{name: a, kind: campaign}}\n"
                 f"  - {{name: b, kind: campaign, {override}}}\n")
    cosim = [sys.executable, "-m", "orchestrator.cli", "run", str(p), "--quiet"]
    seq = subprocess.run([*cosim, "--out", str(tmp_path / "seq")], capture_output=True,
                         text=True, env=env(), timeout=600)
    con = subprocess.run([*cosim, "--out", str(tmp_path / "con"), "--workers", "2"],
                         capture_output=True, text=True, env=env(), timeout=600)
    assert seq.returncode == 2, seq.stderr
    assert con.returncode == 2, con.stderr
    assert fragment in seq.stderr
    # the whole message, from "cosim:" on (Dask may warn before it, e.g. a busy port)
    assert con.stderr[con.stderr.index("cosim: "):] == seq.stderr[seq.stderr.index("cosim: "):]
    study = {e["name"]: e for e in json.loads((tmp_path / "con/study.json").read_text())["stages"]}
    assert study["a"]["status"] == "ok" and study["b"]["status"] == "failed"
    assert fragment.split(": ", 3)[-1] in study["b"]["message"]
    assert len(list((tmp_path / "con/a/trials").glob("trial_*.h5"))) == 2
