"""cosim report on every run directory: a campaign, a study with procedure
stages and a report stage (rerun, STUDY/report.md), figures that name members,
overlay the reference, carry units and keep every trace visible."""
import json
import textwrap

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.campaigns.plotstyle import series_style
from orchestrator.scenario.registry import register_figure, register_stage
from orchestrator.campaigns.report import signal_figure, write_report
from orchestrator.campaigns.rundir import RunDir
from orchestrator.studies.common import publish_report

CALLS = {"report": 0, "figure": []}


@register_stage("test_report_proc")
def _proc(ctx):
    """A procedure stage: no trials, one figure of its own."""
    from orchestrator.studies.common import pyplot, save_figure
    plt = pyplot()
    ctx.rundir.plots_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    save_figure(fig, ctx.rundir.plots_dir / "own.png", dpi=50)
    (ctx.rundir.path / "levels.md").write_text("| level | unit |\n|---|---|\n| 2 | m |\n")
    return {"level": 2.0}


@register_stage("test_report_stage", report=True)
def _report_stage(ctx):
    CALLS["report"] += 1
    learn = json.loads((ctx.rundir.path.parent / "learn/summary.json").read_text())
    publish_report(ctx, f"# study report\n\nlearn ran {len(learn['trials'])} trials, "
                        f"proc level {ctx.outputs['proc']['level']}\n\n"
                        f"![lc](../learn/plots/learning_curve.png)\n")
    return {}


@register_figure("test_campaign_figure")
def _campaign_figure(run_dir, summary, out_dir):
    """Like gantry_case: needs a file only a campaign stage has (the bug: it was applied
    to every stage of a study and raised FileNotFoundError on the first procedure)."""
    (run_dir / "trials/trial_000.h5").stat()
    CALLS["figure"].append(run_dir.name)
    return []


STUDY = """
name: rep_study
duration_s: 1
sets:
  pair: {members: [a, b]}
units:
  clock: {python: "orchestrator.units.mock:Clock", rate: 10}
  gain: {python: "orchestrator.units.mock:Gain", rate: 10, for_each: pair}
sources:
  cmd: {rate: 10, ports: {u: u}}
connections:
  - clock.t -> gain.u
record:
  r: {rate: 10, signals: [clock.t, gain.y, cmd.u]}
campaign:
  max_trials: 2
  stop: max-trials
  blocks:
    - block: test_report_metric
report: {figures: [test_campaign_figure]}
stages:
  - {name: proc, kind: test_report_proc}
  - {name: learn, kind: campaign}
  - {name: report, kind: test_report_stage}
"""

from orchestrator.scenario.registry import BlockOutput, register_block  # noqa: E402


@register_block("test_report_metric")
class _Metric:
    def __init__(self, settings, ctx):
        pass

    def update(self, result, state):
        return BlockOutput(metric=0.5 / (1 + result.index), metric_unit="rad")


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from orchestrator import Scenario
    root = tmp_path_factory.mktemp("report")
    (root / "s.yaml").write_text(STUDY)
    Scenario.load(root / "s.yaml").run(out=root / "out")
    return root / "out"


def test_cosim_report_on_a_study_reruns_its_report_stage_and_skips_procedures(study, capsys):
    CALLS["report"], CALLS["figure"] = 0, []
    assert main(["report", str(study)]) == 0
    assert CALLS["report"] == 1                      # the report stage ran again
    assert CALLS["figure"] == ["learn"]              # the campaign figure on the campaign only
    md = (study / "report.md").read_text()
    assert md.startswith("# study report") and "learn ran 2 trials, proc level 2.0" in md
    # the link written relative to report/ now points from the study directory
    assert "![lc](learn/plots/learning_curve.png)" in md
    assert (study / "learn/plots/learning_curve.png").is_file()
    proc = (study / "proc/report.md").read_text()
    assert "![own](plots/own.png)" in proc and "Note" not in proc
    # a procedure has no trials: no stop reason or best trial, but the table it wrote
    assert "- stage kind test_report_proc (a procedure, no campaign trials)" in proc
    assert "stopped because" not in proc and "best trial" not in proc
    assert "## levels\n\n| level | unit |\n|---|---|\n| 2 | m |" in proc
    learn = (study / "learn/report.md").read_text()
    assert "| trial | error [rad] | status |" in learn and "best trial: 1 (error 250 mrad)" in learn


def test_a_study_whose_scenario_changed_gets_an_index_and_a_note(study, tmp_path):
    import shutil
    copy = tmp_path / "out"
    shutil.copytree(study, copy)
    (study.parent / "s.yaml").write_text(STUDY + "\n# edited\n")
    try:
        assert main(["report", str(copy)]) == 0
    finally:
        (study.parent / "s.yaml").write_text(STUDY)
    md = (copy / "report.md").read_text()
    assert "changed since the study ran (sha256 differs)" in md
    assert "| learn | campaign | ok | [learn/report.md](learn/report.md) |" in md


@register_stage("test_report_fail")
def _failing(ctx):
    raise RuntimeError("failing as asked")


def test_cosim_report_does_not_rerun_a_report_stage_the_run_skipped(tmp_path, capsys):
    """proc fails, so the report stage (reads every stage) is skipped in the run; `cosim
    report` must not run it on the missing outputs but say that it was skipped and why,
    on stderr and in report.md, and still write the other stages' reports."""
    from orchestrator import Scenario
    from orchestrator.api import RunFailed
    (tmp_path / "s.yaml").write_text(STUDY.replace("kind: test_report_proc", "kind: test_report_fail"))
    with pytest.raises(RunFailed):
        Scenario.load(tmp_path / "s.yaml").run(out=tmp_path / "out")
    study = json.loads((tmp_path / "out/study.json").read_text())
    assert [e["status"] for e in study["stages"]] == ["failed", "ok", "skipped"]
    CALLS["report"] = 0
    capsys.readouterr()
    assert main(["report", str(tmp_path / "out")]) == 0
    assert CALLS["report"] == 0                          # not run again
    why = ("stage report (test_report_stage) not rerun: it was skipped in the run "
           "(depends on stage 'proc', which failed)")
    assert f"cosim: note: {why}" in capsys.readouterr().err
    md = (tmp_path / "out/report.md").read_text()
    assert f"**Note:** {why}" in md and "| report | test_report_stage | skipped | |" in md
    assert (tmp_path / "out/learn/report.md").is_file()
    assert not (tmp_path / "out/report").exists()


def test_signal_figure_names_members_overlays_the_reference_and_labels_units(tmp_path):
    from orchestrator.running.trial import TrialResult
    t = np.arange(5) / 10.0

    def res(i, k):
        return TrialResult(i, {"r": t}, {"joint.theta": np.c_[k * t, -k * t]},
                           {"joint.theta": "r"}, {"joint.theta": ["l_elbow", "r_elbow"]},
                           {"joint.theta": "rad"}, {"reference": np.c_[t, -t]})
    from orchestrator.scenario.load import read_scenario
    p = tmp_path / "s.yaml"
    p.write_text(textwrap.dedent("""
        name: s
        duration_s: 0.5
        sets: {j: {members: [l_elbow, r_elbow]}}
        units:
          joint: {python: "orchestrator.units.mock:Gain", rate: 10, for_each: j}
        sources:
          reference: {rate: 10, for_each: j, ports: {theta_d: "{member}"}}
        campaign:
          max_trials: 2
          blocks:
            - block: test_report_metric
              settings: {measured: joint.theta, reference: reference.theta_d}
        """))
    spec = read_scenario(p)
    fig = signal_figure("joint.theta", {0: res(0, 1.0), 3: res(3, 2.0)}, spec)
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels == ["reference reference.theta_d, l_elbow", "reference reference.theta_d, r_elbow",
                      "trial 0, l_elbow", "trial 0, r_elbow", "trial 3, l_elbow", "trial 3, r_elbow"]
    np.testing.assert_array_equal(ax.get_lines()[1].get_ydata(), -t)     # the table's column 2
    assert ax.get_ylabel() == "joint.theta [rad]" and ax.get_xlabel() == "t [s]"
    styles = {(ln.get_linestyle(), ln.get_color()) for ln in ax.get_lines()[2:]}
    assert len(styles) == 4                                              # no two traces alike


def test_series_styles_differ_and_earlier_series_are_wider():
    s = [series_style(i, 4) for i in range(4)]
    assert len({(x["linestyle"], x["marker"], x["color"]) for x in s}) == 4
    assert all(a["lw"] > b["lw"] and a["ms"] > b["ms"] for a, b in zip(s, s[1:]))


def test_report_of_a_plain_campaign_run(mock_runs):
    paths = write_report(mock_runs["campaign"])
    names = {p.name for p in paths}
    assert {"signal_gain.y.png", "signal_clock.t.png", "report.md"} <= names
    assert RunDir(mock_runs["campaign"]).summary()["trials"][0]["index"] == 0
