"""The humanoid's headline numbers over seeds (orchestrator/studies/humanoid/bands.py,
scenarios/humanoid_bands.yaml): the scenario's stages equal the two studies', the bands
equal numpy's on known sweep results, and bands.md says what was measured.

Three kinds of test:

* the scenario against humanoid_study.yaml and humanoid_study_realistic.yaml, merged
  stage by stage (no run): the ideal stages are the ideal study's, the realistic ones
  the realistic study's, so the two robots differ by the effects alone;
* a sweep directory written here with planted values (known results, edge cases:
  failed and pending variants, a value missing, a variant in two pooled sweeps);
* one real sweep of humanoid_bands.yaml through ``cosim run`` on 2 seeds, 4 joints,
  12 s trials and 2 trials per campaign (about a minute of CPU), whose bands are checked
  against the variants' own stage summaries read here with numpy.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from orchestrator.scenario.spec import merge_nodes, plain
from orchestrator.studies.humanoid import bands

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
#: what a stage's scenario may differ in from the study's besides the stage list
TOP_ONLY = ("name", "description", "stages", "sweep", "report")


def _stages(path: Path) -> tuple[dict, dict]:
    """(stage name -> merged scenario document, stage name -> stage entry), plain data."""
    root = yaml.compose(path.read_text())
    out, entries = {}, {}
    stage_nodes = next(v for k, v in root.value if plain(k) == "stages").value
    for node in stage_nodes:
        entry = plain(node)
        over = next((v for k, v in node.value if plain(k) == "overrides"), None)
        doc = plain(merge_nodes(root, over) if over is not None else root)
        out[entry["name"]] = {k: v for k, v in doc.items() if k not in TOP_ONLY}
        entries[entry["name"]] = {k: v for k, v in entry.items() if k != "overrides"}
    return out, entries


def test_ideal_stages_are_the_ideal_studys_and_realistic_ones_the_realistic_studys():
    """Every stage of humanoid_bands.yaml, its overrides merged as the loader merges them
    (``merge_nodes``), equals the same stage of the study it comes from, scenario and
    settings alike; the identification's worker count (1 in a sweep's worker process)
    and the report's optional stages are the only settings allowed to differ."""
    mine, my_entries = _stages(SCEN / "humanoid_bands.yaml")
    ideal, ideal_entries = _stages(SCEN / "humanoid_study.yaml")
    real, real_entries = _stages(SCEN / "humanoid_study_realistic.yaml")
    to_study = {"realistic_from_manual": "wear_from_manual",
                "realistic_from_model": "wear_from_model"}

    def study_name(v):
        """A stage name of humanoid_bands.yaml as the study spells it (other values as given)."""
        if isinstance(v, dict):
            return {k: study_name(x) for k, x in v.items()}
        if isinstance(v, list):
            return [study_name(x) for x in v]
        if isinstance(v, str) and v in mine:
            return to_study.get(v, v.removeprefix("realistic_"))
        return v
    checked = 0
    for name, doc in mine.items():
        realistic = name.startswith("realistic_")
        base_name = study_name(name)
        ref_docs, ref_entries = (real, real_entries) if realistic else (ideal, ideal_entries)
        assert base_name in ref_docs, f"{name}: no stage '{base_name}' in the study"
        assert doc == ref_docs[base_name], f"stage {name} differs from the study's {base_name}"
        e, r = dict(my_entries[name]), dict(ref_entries[base_name])
        assert e["kind"] == r["kind"]
        assert study_name(e.get("tables_from", [])) == r.get("tables_from", []), name
        if realistic:                         # and they read the realistic stages' tables
            assert all(t == "choreography" or t.startswith("realistic_")
                       for t in e.get("tables_from", [])), name
        s, rs = study_name(dict(e.get("settings") or {})), dict(r.get("settings") or {})
        if e["kind"] == "humanoid_identification":
            assert s.pop("workers") == 1
            rs.pop("workers")
        if e["kind"] == "humanoid_report":
            rs = {k: v for k, v in rs.items() if k not in ("gamma_sweep", "noise_floor",
                                                            "decoupling")}
        assert s == rs, f"settings of {name}"
        checked += 1
    assert checked == 13                      # 7 ideal stages (one shared) + 6 realistic
    # and the robots really differ: the realistic campaigns have the three effects
    camp = mine["realistic_from_manual"]
    assert "supply" in camp["units"] and "link" in camp["units"] and "oil" in camp["sources"]
    assert [b["block"] for b in camp["campaign"]["blocks"]] == ["humanoid_ilc", "humanoid_oil"]
    ideal_camp = mine["wear_from_manual"]
    assert set(ideal_camp["units"]) == {"joint", "valve"} and "oil" not in ideal_camp["sources"]
    assert [b["block"] for b in ideal_camp["campaign"]["blocks"]] == ["humanoid_ilc"]
    assert camp["settle_s"] == ideal_camp["settle_s"] == 1     # both robots start at rest


# ---------------------------------------------------------------------------------------
# planted sweep results


def _write(p: Path, doc) -> None:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(doc))


def planted_sweep(out: Path, seeds, rng, *, extra_status=True, supply=True) -> dict:
    """A sweep directory as the engine writes it (sweep.json, variants/<id>/...) with
    random headline numbers; returns ``{seed: {robot: planted values}}``."""
    planted, entries = {}, []
    for s in seeds:
        vid = f"v{s:03d}"
        metrics, curves, pv = {}, {}, {}
        for robot, st in bands.DEFAULT_ROBOTS.items():
            p = pv[robot] = {}
            for camp in bands.CAMPAIGNS:
                n = int(rng.integers(3, 26))
                curve = list(np.sort(rng.uniform(1e-3, 2e-2, n))[::-1])
                best = float(min(curve))
                p[camp] = {"trials": n, "best_error": best, "first_error": curve[0],
                           "last_error": curve[-1], "median_reduction": float(rng.uniform(1, 30)),
                           "joints_halved": int(rng.integers(0, 38)),
                           "stopped": ["max-trials", "error-increased"][int(rng.integers(0, 2))],
                           "share_first": float(rng.uniform(0, 0.5)),
                           "share_best": float(rng.uniform(0, 0.5)),
                           "best_rotary": best * 0.9, "best_linear": best * 2.0}
                k = st[camp]
                _write(out / "variants" / vid / k / "summary.json", {"humanoid": {
                    "final_error_by_kind": {"rotary": best * 0.9, "linear": best * 2.0}}})
                metrics.update({f"{k}.best_error": best, f"{k}.first_error": curve[0],
                                f"{k}.last_error": curve[-1], f"{k}.n_trials": n,
                                f"{k}.trials_to_converge": n,
                                f"{k}.stopped_because": p[camp]["stopped"],
                                f"{k}.median_error_reduction": p[camp]["median_reduction"],
                                f"{k}.n_joints_halved": p[camp]["joints_halved"]})
                curves[k] = curve
            p["chirp_a2"] = int(rng.integers(0, 38))
            p["p_min"] = float(rng.uniform(3.5e6, 4.1e6)) if robot == "realistic" and supply \
                else None
            vdir = out / "variants" / vid
            _write(vdir / st["report"] / "summary.json", {
                "start": {c: {"share_first": p[c]["share_first"], "share_best": p[c]["share_best"]}
                          for c in bands.CAMPAIGNS},
                "supply": {"from_manual": {"p_min": p["p_min"]}} if p["p_min"] else {}})
            _write(vdir / st["identification"] / "summary.json", {
                "n_chirp_within_tolerance_by_parameter": {"a2": p["chirp_a2"]},
                "n_params_within_tolerance": p["chirp_a2"], "n_delay_within_tolerance": 37})
        planted[s] = pv
        entries.append({"id": vid, "values": {"seed": s}, "status": "done",
                        "run_dir": f"variants/{vid}", "metrics": metrics, "curves": curves})
    if extra_status:                          # never counted
        entries.append({"id": "vfailed", "values": {"seed": 900}, "status": "failed",
                        "run_dir": "variants/vfailed", "metrics": {"x": 1.0}, "curves": {}})
        entries.append({"id": "vpending", "values": {"seed": 901}, "status": "pending",
                        "run_dir": "variants/vpending", "metrics": {}, "curves": {}})
    _write(out / "sweep.json", {"scenario": "planted", "scenario_file": str(out / "none.yaml"),
                                "overrides": [], "counts": {"done": len(seeds)},
                                "wall_time_s": 1.0, "variants": entries})
    return planted


def _check(entry: dict, values) -> None:
    """A band entry against numpy on the planted values (the same float operations on
    the same numbers: equal to the last bit is expected; 1e-12 relative leaves room
    for a different but exact summation order only)."""
    a = np.asarray(values, float)
    assert entry["n"] == a.size
    assert entry["median"] == pytest.approx(np.median(a), rel=1e-12)
    assert entry["p5"] == pytest.approx(np.percentile(a, 5), rel=1e-12)
    assert entry["p95"] == pytest.approx(np.percentile(a, 95), rel=1e-12)


def test_bands_equal_numpy_on_planted_results_failed_and_pending_left_out(tmp_path):
    """Seven planted variants (and a failed and a pending one): every band is numpy's
    median and 5/95 % percentile of the seven planted values."""
    rng = np.random.default_rng(7)
    planted = planted_sweep(tmp_path / "s", range(7), rng)
    doc = bands.compute_bands([tmp_path / "s"])
    assert doc["n_variants"] == 7 and doc["seeds"] == list(range(7))
    assert doc["not_done"] == {"vfailed": "failed", "vpending": "pending"}
    for robot in bands.DEFAULT_ROBOTS:
        rd = doc["robots"][robot]
        for camp in bands.CAMPAIGNS:
            pv = [planted[s][robot][camp] for s in range(7)]
            for key in ("trials", "best_error", "first_error", "last_error", "share_first",
                        "share_best", "best_rotary", "best_linear"):
                _check(rd[camp][key], [p[key] for p in pv])
            _check(rd[camp]["median_reduction"], [p["median_reduction"] for p in pv])
            _check(rd[camp]["joints_halved"], [p["joints_halved"] for p in pv])
            _check(rd[camp]["stopped_by_rule"], [p["stopped"] == "error-increased" for p in pv])
            # the learning curve's band at trial 1: every seed ran it
            _check({**{k: rd["curves"][camp][k][0] for k in ("median", "p5", "p95", "n")}},
                   [p["first_error"] for p in pv])
        _check(rd["robot"]["chirp_a2"], [planted[s][robot]["chirp_a2"] for s in range(7)])
        c = rd["claims"]["model_stops_earlier"]
        assert c["n"] == 7 and c["n_true"] == sum(
            planted[s][robot]["from_model"]["trials"] < planted[s][robot]["from_manual"]["trials"]
            for s in range(7))
    assert doc["robots"]["ideal"]["robot"]["p_supply_min"]["n"] == 0      # no supply: left out
    _check(doc["robots"]["realistic"]["robot"]["p_supply_min"],
           [planted[s]["realistic"]["p_min"] for s in range(7)])


def test_pooled_sweeps_count_a_variant_once(tmp_path):
    """Seeds 0..4 and 3..7 in two sweep directories: 8 distinct variants (3 and 4 once),
    their band numpy's over the 8."""
    p1 = planted_sweep(tmp_path / "a", range(5), np.random.default_rng(1), extra_status=False)
    p2 = planted_sweep(tmp_path / "b", range(3, 8), np.random.default_rng(2), extra_status=False)
    doc = bands.compute_bands([tmp_path / "a", tmp_path / "b"])
    assert doc["n_variants"] == 8 and sorted(doc["seeds"]) == list(range(8))
    planted = {**p2, **p1}                         # the first directory's copy is taken
    _check(doc["robots"]["ideal"]["from_manual"]["best_error"],
           [planted[s]["ideal"]["from_manual"]["best_error"] for s in range(8)])


def test_bad_input_exits_2_naming_the_file_or_the_missing_stage(tmp_path):
    """No sweep.json: exit 2 naming it; variants without the realistic campaigns (the
    wear Monte-Carlo's stages): exit 2 naming the stage and the stages there are."""
    (tmp_path / "empty").mkdir()
    r = subprocess.run([sys.executable, "-m", "orchestrator.studies.humanoid.bands",
                        str(tmp_path / "empty")], capture_output=True, text=True)
    assert r.returncode == 2 and f"{tmp_path / 'empty' / 'sweep.json'}: no sweep record" in r.stderr
    planted_sweep(tmp_path / "s", range(2), np.random.default_rng(3), extra_status=False)
    doc = json.loads((tmp_path / "s" / "sweep.json").read_text())
    for v in doc["variants"]:
        v["metrics"] = {k: x for k, x in v["metrics"].items() if not k.startswith("realistic_")}
    (tmp_path / "s" / "sweep.json").write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "orchestrator.studies.humanoid.bands",
                        str(tmp_path / "s")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "no campaign stage 'realistic_from_manual' (realistic from_manual; stages with " \
           "metrics: wear_from_manual, wear_from_model)" in r.stderr
    assert not (tmp_path / "s" / "bands.md").exists()


# ---------------------------------------------------------------------------------------
# one real sweep

TINY = ("sweep.seeds=2,duration_s=12,campaign.max_trials=2,"
        "sets.joints.members=[l_elbow_bend, l_shoulder, head_nod, l_index],"
        "stages.identification.settings.white_s=5,"
        "stages.realistic_identification.settings.white_s=5")


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory):
    """humanoid_bands.yaml on 2 seeds, 4 joints, 12 s, 2 trials (README's quick look)."""
    out = tmp_path_factory.mktemp("bands") / "sweep"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run",
                        str(SCEN / "humanoid_bands.yaml"), "--out", str(out), "--workers", "1",
                        "--quiet", "--set", TINY], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run([sys.executable, "-m", "orchestrator.studies.humanoid.bands", str(out)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    return out


def test_real_sweep_bands_are_numpys_of_the_variants_own_summaries(tiny_sweep):
    """Each band of bands.json against numpy on the numbers read here from the variants'
    stage directories (summary.json of the campaigns, report and identification stages),
    not through sweep.json."""
    doc = json.loads((tiny_sweep / "bands.json").read_text())
    assert doc["n_variants"] == 2 and sorted(doc["seeds"]) == [0, 1]
    vdirs = [tiny_sweep / "variants" / vid for vid in doc["variant_ids"]]
    for robot, st in bands.DEFAULT_ROBOTS.items():
        for camp in bands.CAMPAIGNS:
            summ = [json.loads((d / st[camp] / "summary.json").read_text()) for d in vdirs]
            rep = [json.loads((d / st["report"] / "summary.json").read_text()) for d in vdirs]
            rd = doc["robots"][robot][camp]
            _check(rd["best_error"], [s["best_error"] for s in summ])
            _check(rd["first_error"], [s["trials"][0]["error"] for s in summ])
            _check(rd["trials"], [len(s["trials"]) for s in summ])
            _check(rd["median_reduction"], [s["humanoid"]["median_error_reduction"] for s in summ])
            _check(rd["share_best"], [r["start"][camp]["share_best"] for r in rep])
            kinds = [s["humanoid"]["final_error_by_kind"] for s in summ]
            _check(rd["best_rotary"], [k["rotary"] for k in kinds])
            _check(rd["best_linear"], [k["linear"] for k in kinds])
            # eq. (3) is a mean RMS error of a few mrad: a number outside 0.1-100 mrad is a bug
            assert all(1e-4 < s["best_error"] < 0.1 for s in summ)
        ident = [json.loads((d / st["identification"] / "summary.json").read_text()) for d in vdirs]
        _check(doc["robots"][robot]["robot"]["chirp_a2"],
               [i["n_chirp_within_tolerance_by_parameter"]["a2"] for i in ident])
        _check(doc["robots"][robot]["robot"]["chirp_T"],
               [i["n_chirp_within_tolerance_by_parameter"]["T"] for i in ident])
    # the realistic robot has the supply (its pressure sags below 600 psi), the ideal none
    sup = doc["robots"]["realistic"]["robot"]["p_supply_min"]
    assert sup["n"] == 2 and 3.0e6 < sup["median"] < 600 * bands.PSI
    assert doc["robots"]["ideal"]["robot"]["p_supply_min"]["n"] == 0


def test_real_sweep_report_has_both_robots_beside_the_paper(tiny_sweep):
    """bands.md: a table per campaign with ideal, realistic and the paper's trial counts,
    the seed count flagged (2 < 20), the figures it links written as PNG files."""
    text = (tiny_sweep / "bands.md").read_text()
    doc = json.loads((tiny_sweep / "bands.json").read_text())
    assert "over 2 seeds, ideal vs realistic robot" in text
    assert "**Only 2 seeds** (issue 10 asks for at least 20)." in text
    assert "| headline number | unit | ideal | realistic | paper |" in text
    for camp, paper in (("from_manual", "18"), ("from_model", "9")):
        e = doc["robots"]["ideal"][camp]["trials"]
        er = doc["robots"]["realistic"][camp]["trials"]
        row = (f"| trials until learning stopped |  | {e['median']:.3g} [{e['p5']:.3g}, "
               f"{e['p95']:.3g}] | {er['median']:.3g} [{er['p5']:.3g}, {er['p95']:.3g}] | "
               f"{paper} |")
        assert row in text
    e = doc["robots"]["realistic"]["from_model"]["best_error"]
    assert f"{e['median'] * 1e3:.3g} [{e['p5'] * 1e3:.3g}, {e['p95'] * 1e3:.3g}]" in text
    for fig in ("plots/bands.png", "plots/bands_learning.png"):
        assert f"]({fig})" in text
        assert (tiny_sweep / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bands_name_what_each_robot_switches_on(tiny_sweep):
    """The robots line of bands.md comes from the scenario: both robots start at rest,
    only the realistic one has the supply, the bus timing and the oil temperature."""
    models = json.loads((tiny_sweep / "bands.json").read_text())["robot_models"]
    assert models["ideal"].startswith("**ideal** (constant 600 psi supply, no other effect)")
    for robot in ("ideal", "realistic"):
        assert "Trials start at rest (1 s settle phase" in models[robot], models[robot]
    for effect in ("bus timing:", "supply: shared HydraulicSupply", "oil temperature: from a "
                   "cold start at 20 C"):
        assert effect in models["realistic"] and effect not in models["ideal"], effect
    text = (tiny_sweep / "bands.md").read_text()
    assert f"ideal robot: {models['ideal']}; realistic robot: {models['realistic']}" in text
