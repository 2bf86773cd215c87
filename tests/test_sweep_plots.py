"""Figures and report.md of a sweep (orchestrator.sweeps.plots), from its sweep.json.

The sweep.json is written by the real SweepRecord of a real expanded sweep
(the demo joint, axes whose values are a mapping and a list, 2 seeds); the
variants' metrics are set here, so the medians and bands in report.md are
known numbers (no simulation is run: this tests the grouping and plotting).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from orchestrator.sweeps.expand import load_sweep
from orchestrator.sweeps.plots import write_plots
from orchestrator.sweeps.results import SweepRecord

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenarios" / "demo_joint.yaml"
P = "units.valve.parameters"
S = "record.command_rate.signals"

SWEEP = f"""
sweep:
  zip:
    {P}: [{{K_theta: 1.5}}, {{K_theta: 3.0}}]
    {S}: [[joint.theta], [joint.theta, command.theta_c]]
  seeds: 2
"""


def test_axes_of_mappings_and_lists_are_grouped_plotted_and_reported(tmp_path):
    """Values that are mappings or lists (unhashable: the grouping raised TypeError) are
    grouped by their JSON text: 2 groups of 2 seeds, each metric's median and range over
    its own 2 variants, a figure per metric and axis with one tick per value."""
    text = DEMO.read_text().replace("file: demo/", f"file: {DEMO.parent}/demo/")
    (tmp_path / "s.yaml").write_text(text + SWEEP)
    scen, sweep = load_sweep(tmp_path / "s.yaml", instantiate=False)
    assert len(sweep.variants) == 4
    out = tmp_path / "out"
    rec = SweepRecord(out, scen, sweep)
    # best error (rad): 0.1 / 0.3 for the soft valve's two seeds, 0.02 / 0.04 for the stiff
    errors = {(1.5, 7): 0.1, (1.5, 8): 0.3, (3.0, 7): 0.02, (3.0, 8): 0.04}
    for v in sweep.variants:
        e = errors[(v.values[P]["K_theta"], v.values["seed"])]
        rec.update({"id": v.id, "status": "done", "message": "",
                    "metrics": {"best_error": e, "n_trials": 2},
                    "curves": {"": [2 * e, e]}, "arrays": {},
                    "units": {"best_error": "rad", "n_trials": "1"}})
    rec.write()
    files = write_plots(out)
    names = {p.name for p in files}
    for m in ("best_error", "n_trials"):
        for key in (P, S, "seed"):
            assert f"{m}__vs__{key}.png" in names
    assert "learning_curves.png" in names and all(p.is_file() for p in files)
    md = (out / "report.md").read_text()
    soft = 'valve.parameters={"K_theta": 1.5}, command_rate.signals=["joint.theta"] (n=2)'
    stiff = ('valve.parameters={"K_theta": 3.0}, command_rate.signals=["joint.theta", '
             '"command.theta_c"] (n=2)')
    head = next(line for line in md.splitlines() if line.startswith("| metric"))
    assert head == f"| metric | {soft} | {stiff} |"
    # two variants a group: median = their mean, 5 / 95 % linearly interpolated between
    # them (numpy.percentile): lo + 0.05 (hi - lo), lo + 0.95 (hi - lo)
    row = next(line for line in md.splitlines() if line.startswith("| best_error (rad)"))
    assert row == "| best_error (rad) | 0.2 [0.11, 0.29] | 0.03 [0.021, 0.039] |"
    # the figure against the mapping axis: one tick per value, labelled by its JSON text
    import matplotlib
    matplotlib.use("Agg")
    from orchestrator.sweeps import plots
    captured = {}
    real = plots.save_figure

    def keep(fig, path, **kw):
        captured[Path(path).name] = fig
        return real(fig, path, **kw)

    plots.save_figure = keep
    try:
        write_plots(out)
    finally:
        plots.save_figure = real
    ax = captured[f"best_error__vs__{P}.png"].axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ['{"K_theta": 1.5}',
                                                           '{"K_theta": 3.0}']
    median = ax.get_lines()[1]                                     # after the dots
    np.testing.assert_allclose(median.get_ydata(), [0.2, 0.03], rtol=1e-12)   # float sums
    assert json.loads((out / "sweep.json").read_text())["counts"]["done"] == 4
