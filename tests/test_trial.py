"""Trials: failures mid-trial keep what was recorded; bit-identical reruns;
the three FMU reset paths; bounded memory over 2,000 reset cycles."""
import textwrap
from pathlib import Path

import numpy as np
import pytest

from orchestrator.scenario import load_scenario
from orchestrator.system import System
from orchestrator.trial import run_trial
from orchestrator.units import FmuUnit

MOCK = "orchestrator.mock_units"
DEMO = "scenarios/demo_joint.yaml"


def load(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(textwrap.dedent(text))
    return load_scenario(p)


@pytest.mark.parametrize("cls", ["FailAt", "FailAtCopiedLog"], ids=["log-list", "log-property"])
def test_python_unit_failure_stops_the_trial_and_keeps_the_rows(tmp_path, cls):
    # log-property: the unit's log_lines is a property returning a copy; the error
    # still quotes the line logged at the failure (the engine reads a live view)
    s = load(tmp_path, f"""
        name: fails
        duration_s: 1
        units:
          clock: {{python: "{MOCK}:Clock", rate: 100}}
          bad: {{python: "{MOCK}:{cls}", rate: 100, parameters: {{t_fail: 0.5}}}}
        connections:
          - clock.t -> bad.u
        record:
          r: {{rate: 100, signals: [clock.t, bad.y]}}
        """)
    with System(s) as sys_:
        r = run_trial(sys_)
    assert r.status == "failed"
    e = r.error
    assert e.unit == "bad" and e.time == pytest.approx(0.5, abs=1e-12)
    assert "RuntimeError: deliberate failure" in e.status
    assert any("deliberate failure at t=0.5" in line for line in e.log)
    # rows of ticks 0 .. 0.5 s were recorded before the failing doStep
    assert len(r.time["r"]) == 51 and r.time["r"][-1] == 0.5
    np.testing.assert_allclose(r.signals["clock.t"], r.time["r"], rtol=2.3e-16, atol=0)
    np.testing.assert_array_equal(r.signals["bad.y"][1:], r.signals["clock.t"][:-1])
    assert r.t_end == pytest.approx(0.5)


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_fmu_fed_an_invalid_value_reports_unit_time_status_and_its_log(tmp_path, builtin_fmus,
                                                                        version):
    path = builtin_fmus[("HydraulicJoint", version)]
    s = load(tmp_path, f"""
        name: nan_into_fmu
        duration_s: 1
        units:
          cmd: {{python: "{MOCK}:FailAt", rate: 1000, parameters: {{t_fail: 0.3, nan: 1}},
                inputs: {{u: 0.02}}}}
          joint: {{fmu: {path}, rate: 1000, parameters: {{theta0: 1.0}}}}
        connections:
          - cmd.y -> joint.valve_cmd
        record:
          r: {{rate: 1000, signals: [joint.theta_true]}}
        """)
    with System(s) as sys_:
        r = run_trial(sys_)
        again = run_trial(sys_)              # the failed FMU is reset for the next trial
    assert r.status == "failed"
    e = r.error
    assert e.unit == "joint" and e.time == pytest.approx(0.3, abs=1e-9)
    assert e.status in ("Error", "Discard", "Fatal") or "rror" in e.status
    assert any("valve_cmd" in line for line in e.log), e.log
    n = len(r.time["r"])
    assert 299 <= n <= 301 and np.all(np.isfinite(r.signals["joint.theta_true"]))
    assert r.signals["joint.theta_true"][n - 1] > 1.0      # the joint moved before the NaN
    assert "joint" in str(e) and "t=0.3" in str(e)
    np.testing.assert_array_equal(again.signals["joint.theta_true"], r.signals["joint.theta_true"])


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_the_error_quotes_the_failing_fmus_log_not_the_newest_ones(tmp_path, builtin_fmus,
                                                                   version):
    # 'joint' is instantiated before 'bystander' (an FMU of the same model):
    # the FMI 2 logger proxy of fmpy used to send joint's messages to bystander
    path = builtin_fmus[("HydraulicJoint", version)]
    s = load(tmp_path, f"""
        name: two_fmus
        duration_s: 0.5
        units:
          cmd: {{python: "{MOCK}:FailAt", rate: 1000, parameters: {{t_fail: 0.1, nan: 1}},
                inputs: {{u: 0.02}}}}
          joint: {{fmu: {path}, rate: 1000, parameters: {{theta0: 1.0}}}}
          bystander: {{fmu: {path}, rate: 1000, inputs: {{valve_cmd: 0.0}}}}
        connections:
          - cmd.y -> joint.valve_cmd
        record:
          r: {{rate: 1000, signals: [joint.theta_true, bystander.theta_true]}}
        """)
    with System(s) as sys_:
        r = run_trial(sys_)
        bystander_log = list(sys_.units["bystander"].log_lines)
        joint_log = list(sys_.units["joint"].log_lines)
    assert r.status == "failed" and r.error.unit == "joint"
    assert any("non-finite" in line and "valve_cmd" in line for line in r.error.log), r.error.log
    assert any("valve_cmd" in line for line in joint_log)
    assert not any("valve_cmd" in line for line in bystander_log), bystander_log


def test_reruns_are_bit_identical_and_the_seed_matters(tmp_path):
    s = load_scenario(DEMO)
    with System(s) as a:
        r1 = run_trial(a)
        r2 = run_trial(a)                    # after a reset
    with System(load_scenario(DEMO)) as b:   # a fresh build
        r3 = run_trial(b)
    for name in r1.signals:
        np.testing.assert_array_equal(r1.signals[name], r2.signals[name])
        np.testing.assert_array_equal(r1.signals[name], r3.signals[name])
    # the measured position carries sensor noise seeded from the scenario seed
    demo_dir = Path(DEMO).resolve().parent
    text = Path(DEMO).read_text().replace("seed: 7", "seed: 8")
    p = tmp_path / "other_seed.yaml"
    p.write_text(text.replace("file: demo/", f"file: {demo_dir}/demo/"))
    with System(load_scenario(p)) as c:
        r4 = run_trial(c)
    diff = np.abs(r4.signals["joint.theta"] - r1.signals["joint.theta"])
    assert diff.max() > 0
    assert diff.max() < 0.01                 # noise, not a different motion


@pytest.mark.parametrize("path_taken", ["state", "reset", "reinstantiate"])
def test_fmu_reset_paths_give_identical_trials(path_taken, monkeypatch):
    s = load_scenario(DEMO)
    with System(s) as sys_:
        ref = run_trial(sys_)
        joint = sys_.units["joint"]
        assert isinstance(joint, FmuUnit) and joint._state is not None
        before = joint.binding().instance
        if path_taken != "state":
            for u in sys_.units.values():
                u._state = None              # as if canGetAndSetFMUstate were false
        if path_taken == "reinstantiate":
            for u in sys_.units.values():
                def broken_reset(*a, _u=u):
                    raise Exception("reset not supported")
                monkeypatch.setattr(u.slave, "reset", broken_reset)
        r = run_trial(sys_)
        if path_taken == "reinstantiate":
            assert joint.reinstantiations == 1 and joint.binding().instance != before
        else:
            assert joint.binding().instance == before
    for name in ref.signals:
        np.testing.assert_array_equal(r.signals[name], ref.signals[name])


def _rss_mb() -> float:
    import os
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_two_thousand_reset_cycles_keep_memory_flat():
    s = load_scenario(DEMO)
    with System(s) as sys_:
        def cycle():
            sys_.reset()
            sys_.engine.run(0, 30)           # 10 ms of both FMUs
        for _ in range(200):                 # warm-up: allocator pools, caches
            cycle()
        start = _rss_mb()
        for _ in range(2000):
            cycle()
        growth = _rss_mb() - start
        assert sys_.units["joint"].resets == 2200
    assert growth < 20.0, f"RSS grew by {growth:.1f} MB over 2,000 reset cycles"
