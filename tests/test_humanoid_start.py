"""Issue 10, done-when: "in every campaign the first 0.5 s contributes under
10 % of the final eq. (3)" - checked cheaply on every shipped humanoid
campaign scenario.

Why a take at rest: the share of the first 0.5 s grows as learning removes
the rest of the error (ideal study, from model inversion: 3 % of eq. (3) in
trial 1, 41 % at the best trial), so a short campaign on the real motion
cannot see it. Holding the rest pose, the rest of the error is only what ILC
removes in a few trials (the static droop) and sensor noise, so whatever a
trial's start adds stays in the first 0.5 s and shows at once: a harder test
than the real motion, whose remaining error is larger. With trials starting
at rest (``settle_s``) the first 0.5 s then hold their time share of the
noise, 1 - sqrt(1 - 0.5/6) = 4.3 % of a 6 s trial; starting from the table's
theta0 they hold 36 % in trial 1 and 75 % after six (measured on
humanoid_wear.yaml without settle_s, a finger, the elbow and the head).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
JOINTS = ["l_index", "l_elbow_bend", "head_nod"]   # a finger (the sag), an arm, the head
DURATION = 6.0                                      # s
TRIALS = 3

SCENARIOS = [
    pytest.param("humanoid_wear.yaml", id="wear"),
    pytest.param("humanoid_from_model.yaml", id="from_model"),
    pytest.param("humanoid_study_realistic.yaml", id="study_realistic"),
    pytest.param("humanoid_compare_laws.yaml", id="compare_laws"),
    pytest.param("humanoid_study.yaml", id="study_ideal"),
    pytest.param("humanoid_wear_montecarlo.yaml", id="wear_montecarlo"),   # base: humanoid_wear
    # humanoid_wear_vendor_joint.yaml is humanoid_wear.yaml with one vendor FMU
    # built by pythonfmu3 (tests/test_members.py runs it); it has settle_s: 1 too
]


def _rest_take(tmp_path, name):
    """The scenario cut to JOINTS and DURATION, worn (K_theta / 4 where degradable,
    as every shipped campaign), no stages or sweep, TRIALS trials."""
    from orchestrator.checks.validate import load_scenario
    from orchestrator.scenario.load import compose_file
    from orchestrator.scenario.spec import plain
    root, _, _ = compose_file(REPO / "scenarios" / name)    # merged over its base: file
    doc = plain(root)
    doc.update(name=f"start_{Path(name).stem}", duration_s=DURATION)
    doc["sets"]["joints"].update(table=str(REPO / "plants" / "humanoid" / "joints.csv"),
                                 members=JOINTS)
    for k in ("stages", "sweep"):
        doc.pop(k, None)
    doc["campaign"].update(max_trials=TRIALS, stop="max-trials")
    doc["units"]["valve"]["parameters"]["K_theta"] = {"column": "K_theta", "scale": 0.25,
                                                      "where": "degradable"}
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(doc))
    return load_scenario(path)


@pytest.mark.parametrize("name", SCENARIOS)
def test_first_half_second_is_under_a_tenth_of_eq3(tmp_path, name):
    """A take holding the choreography's rest pose (its first row) for 6 s,
    three ILC trials: the first 0.5 s contribute < 10 % of eq. (3)
    (:func:`controllers.ilc.window_share`) in every trial, the best included."""
    from controllers.ilc import window_share
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.rundir import RunDir
    from orchestrator.studies.humanoid.joints import robot_of
    from orchestrator.studies.humanoid.results import read_theta
    from orchestrator.studies.humanoid.tables import n_rows
    scen = _rest_take(tmp_path, name)
    robot = robot_of(scen)
    rows = n_rows(scen, "command")
    rest = robot.choreography(seed=0, duration=DURATION).command[:1]
    hold = np.repeat(rest, rows, axis=0)
    res = run_campaign(scen, RunDir(tmp_path / "run"),
                       initial_tables={"command": hold, "reference": hold})
    assert res.status == "ok", res.message
    shares = []
    for i in range(TRIALS):
        t, theta, _ = read_theta(tmp_path / "run", i)
        shares.append(window_share(hold[: len(t)] - theta, 120.0, 0.5))
    assert max(shares) < 0.10, shares
