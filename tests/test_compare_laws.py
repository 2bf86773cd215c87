"""The compare_laws stage (orchestrator/studies/compare_laws.py) on the stage graph.

Its laws are parts of the stage (``register_stage(parts=...)``): a study run
on a real 2-worker Dask LocalCluster (orchestrator.sweeps.stages) runs each
law as a node depending on the stage the laws read, and the table as the
node after all of them; the sequential study runs the laws one after the
other inside the stage. The study is the demo joint (HydraulicJoint and
ValveController FMUs, P-type ILC with three gains/leads as the "laws"),
whose compare stage starts from an earlier campaign's best command, so the
laws' input moves between worker processes. Both runs are compared bit for
bit (bench/compare_runs.py: every number of every JSON, HDF5 and npz file,
wall times excluded) with each other and with each law run on its own by
run_campaign, which is what the stage did before it had parts.
"""
from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.campaigns.campaign import _load_outputs, run_campaign, run_study
from orchestrator.campaigns.rundir import RunDir
from orchestrator.campaigns.stage_graph import node_graph, stage_graph
from orchestrator.checks.validate import load_scenario
from orchestrator.scenario.types import BlockSpec, CampaignSpec
from orchestrator.sweeps.stages import run_study_concurrent

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenarios" / "demo_joint.yaml"
#: timings of this machine, not results (the table's wall time per trial)
TIMING = ["--exclude-key", "wall_per_trial_s", "--exclude-key", "update_s_mean"]

LAWS = {"g05": {}, "g03": {"gamma": 0.3}, "lead2": {"lead": 2}}
STUDY = """
modules: [stage_graph_kinds]
stages:
  - {name: a, kind: campaign}
  - name: compare
    kind: compare_laws
    tables_from: [a]
    settings:
      block: graph_test_law_ilc
      max_trials: 2
      stop: max-trials
      after_k: 1
      base: {command: command.theta_c, reference: reference.theta_d, measured: joint.theta,
             gamma: 0.5, cutoff_hz: 5.0, order: 2, lower: 0.0, upper: 2.2}
      laws:
"""


def study(tmp_path: Path, laws: dict = LAWS) -> Path:
    text = DEMO.read_text().replace("file: demo/", f"file: {DEMO.parent}/demo/")
    text = text.replace("max_trials: 8", "max_trials: 2")
    body = STUDY + "".join(f"        - {{name: {n}, settings: {json.dumps(s)}}}\n"
                           for n, s in laws.items())
    p = tmp_path / "study.yaml"
    p.write_text(text + body)
    return p


def compare_runs(a: Path, b: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "bench" / "compare_runs.py"), str(a), str(b),
                           *TIMING], capture_output=True, text=True)


def test_each_law_is_a_node_after_the_stage_it_reads_and_the_table_after_all(tmp_path):
    scen = load_scenario(study(tmp_path))
    assert stage_graph(scen) == {"a": [], "compare": ["a"]}
    assert node_graph(scen) == {"a": [], "compare/g05": ["a"], "compare/g03": ["a"],
                                "compare/lead2": ["a"],
                                "compare": ["a", "compare/g05", "compare/g03", "compare/lead2"]}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare")
    scen = load_scenario(study(tmp))
    seq = run_study(scen, tmp / "seq")
    con = run_study_concurrent(scen, tmp / "con", workers=2)
    # each law on its own, as the stage ran them before they were parts
    st = next(s for s in scen.stages if s.name == "compare")
    tables = _load_outputs(RunDir(tmp / "seq" / "a"))["tables"]
    for name, law in LAWS.items():
        one = copy.copy(st.scenario)
        merged = {**st.settings["base"], **law, "store_error": True}
        one.campaign = CampaignSpec(st.loc, 2, "max-trials", None,
                                    [BlockSpec("graph_test_law_ilc", st.loc, merged)])
        r = run_campaign(one, RunDir(tmp / "alone" / name), initial_tables=tables,
                         stage=f"compare/{name}")
        assert r.status == "ok", r.message
    return tmp, seq, con


def test_concurrent_compare_laws_is_bit_identical_to_sequential(runs):
    tmp, seq, con = runs
    assert seq == con == ("ok", "")
    r = compare_runs(tmp / "seq", tmp / "con")
    assert r.returncode == 0, r.stdout + r.stderr
    # the comparison saw every law's FMU trials (a: 2, three laws: 2 each)
    assert len(list((tmp / "con").glob("**/trials/trial_*.h5"))) == 8
    for run in ("seq", "con"):
        table = json.loads((tmp / run / "compare" / "compare_laws.json").read_text())
        assert [row["law"] for row in table["rows"]] == list(LAWS)
        assert all(row["trials"] == 2 and row["status"] == "ok" for row in table["rows"])
    # the laws differ (a comparison of three copies of one law would pass the above)
    finals = [row["final_error"] for row in table["rows"]]
    assert len(set(finals)) == 3, finals
    assert (tmp / "con" / "compare" / "stage.g03.log").is_file()      # a part ran as a node


def test_each_law_equals_its_campaign_run_alone(runs):
    tmp, _, _ = runs
    for run in ("seq", "con"):
        for name in LAWS:
            r = compare_runs(tmp / "alone" / name, tmp / run / "compare" / name)
            assert r.returncode == 0, f"{run}/{name}: " + r.stdout + r.stderr


def test_a_failing_law_fails_the_stage_with_its_message_in_both_runs(tmp_path):
    """A law whose block refuses its settings: the sequential stage fails with the
    block's message; the concurrent one fails the same way once its parts are in."""
    scen = load_scenario(study(tmp_path, {"g05": {}, "bad": {"gamma": "strong"}}))
    seq = run_study(scen, tmp_path / "seq")
    con = run_study_concurrent(scen, tmp_path / "con", workers=2)
    assert seq[0] == con[0] == "failed"
    assert seq[1] == con[1] and "strong" in seq[1], (seq, con)
    for run in ("seq", "con"):
        st = json.loads((tmp_path / run / "study.json").read_text())["stages"]
        assert [e["status"] for e in st] == ["ok", "failed"]
