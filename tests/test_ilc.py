"""ILC updates: the P-type update of seed 000 (section IV-A) with its limits,
error metric (3) and stop rule; the Q/L update of seed 001 (section 5)."""
import numpy as np
import pytest

from controllers.identification import simulate_sopdt
from controllers.ilc import (CommandLimits, StopRule, enforce_limits, error_metric, joint_rms,
                             ptype_update, relative_norm_percent)

FS = 120.0
JOINT = dict(a2=0.0028, a1=0.075, a0=1.0, T=0.025)


def plant(u):
    """Known linear plant: eq. (2) joint at rest at 0 before t = 0, ZOH command at 120 Hz."""
    return np.column_stack([simulate_sopdt(np.concatenate([[0.0], u[:, j]]), FS, **JOINT, offset=0.0)[1:]
                            for j in range(u.shape[1])])


UPDATE = dict(gamma=0.5, fs=FS, cutoff_hz=4.0, order=2, lead=3, limits=None)


def update_matrix(n):
    """The P-type update (filtfilt + lead) is linear: its matrix column by column."""
    eye = np.eye(n)
    return np.column_stack([ptype_update(np.zeros((n, 1)), eye[:, [k]], **{**UPDATE, "gamma": 1.0}).command[:, 0]
                            for k in range(n)])


def test_one_iteration_matches_the_lifted_prediction():
    n = 360
    t = np.arange(n) / FS
    r = (0.2 * np.sin(2 * np.pi * 0.7 * t) * np.sin(np.pi * t / t[-1]) ** 2)[:, None]
    u0 = r.copy()
    e0 = r - plant(u0)
    u1 = ptype_update(u0, e0, **UPDATE).command
    e1 = r - plant(u1)
    impulse = np.zeros((n, 1)); impulse[0] = 1.0
    g = plant(impulse)[:, 0] - 0.0
    G = np.array([[g[i - k] if i >= k else 0.0 for k in range(n)] for i in range(n)])
    M = np.eye(n) - UPDATE["gamma"] * G @ update_matrix(n)
    assert np.max(np.abs(e1[:, 0] - M @ e0[:, 0])) < 1e-10 * np.max(np.abs(e0))
    ratio = np.linalg.norm(e1) / np.linalg.norm(e0)
    assert ratio <= np.linalg.norm(M, 2) + 1e-12


def test_error_contracts_at_the_frequency_wise_rate():
    """Mid-record, a sinusoidal error shrinks by |1 - gamma F(w) G(e^iw) e^(i w lead)| per trial."""
    n = int(40 * FS)
    f0 = 1.2  # Hz, the dominant frequency of the reference
    t = np.arange(n) / FS
    r = 0.1 * np.sin(2 * np.pi * f0 * t)[:, None]
    u = r.copy()
    mid = slice(int(10 * FS), int(30 * FS))
    rms = []
    for _ in range(5):
        e = r - plant(u)
        rms.append(np.sqrt(np.mean(e[mid] ** 2)))
        u = ptype_update(u, e, **UPDATE).command
    impulse = np.zeros((600, 1)); impulse[0] = 1.0
    g = plant(impulse)[:, 0]
    w = 2 * np.pi * f0 / FS
    G = np.sum(g * np.exp(-1j * w * np.arange(g.size)))
    F = 1 / (1 + (f0 / UPDATE["cutoff_hz"]) ** (2 * UPDATE["order"]))  # forward-backward Butterworth
    predicted = abs(1 - UPDATE["gamma"] * F * G * np.exp(1j * w * UPDATE["lead"]))
    measured = np.array(rms[1:]) / np.array(rms[:-1])
    assert 0.3 < predicted < 0.9  # a test that is neither trivial convergence nor none
    np.testing.assert_allclose(measured, predicted, rtol=0.02)


def test_metric_is_mean_of_joint_rms():
    t = np.arange(1200) / FS
    e = np.column_stack([np.full(t.size, 0.02), 0.04 * np.sqrt(2) * np.sin(2 * np.pi * t), np.zeros(t.size)])
    np.testing.assert_allclose(joint_rms(e), [0.02, 0.04, 0.0], atol=1e-12)
    assert error_metric(e) == pytest.approx(0.02, rel=1e-9)  # (0.02 + 0.04 + 0) / 3


def test_relative_norm_eq31():
    e0 = np.column_stack([np.ones(10), 2 * np.ones(10)])
    np.testing.assert_allclose(relative_norm_percent(0.25 * e0, e0), [25.0, 25.0])
    with pytest.raises(ValueError, match="zero"):
        relative_norm_percent(e0, np.zeros_like(e0))


def test_stop_rule_stops_at_first_rise_and_keeps_best():
    rule = StopRule(max_trials=20, converged_rel_change=None)
    metrics = [1.0, 0.7, 0.5, 0.45, 0.46, 0.30]
    stops = [rule.observe(m, command=f"u{i}") for i, m in enumerate(metrics[:5])]
    assert stops == [False, False, False, False, True]
    assert rule.best_index == 3 and rule.best_command == "u3"
    assert rule.stopped_because == "error-increased"
    with pytest.raises(RuntimeError):
        rule.observe(0.1)


def test_stop_rule_max_trials_converged_and_divergence():
    rule = StopRule(max_trials=3, converged_rel_change=None)
    assert [rule.observe(m) for m in (3.0, 2.0, 1.0)] == [False, False, True]
    assert rule.stopped_because == "max-trials" and rule.best_index == 2
    rule = StopRule(max_trials=10, converged_rel_change=0.01)
    assert [rule.observe(m) for m in (1.0, 0.5, 0.499)] == [False, False, True]
    assert rule.stopped_because == "converged" and rule.best_index == 2
    rule = StopRule(max_trials=10, converged_rel_change=None)
    assert [rule.observe(m) for m in (1.0, float("nan"))] == [False, True]
    assert rule.stopped_because == "error-increased" and rule.best_index == 0


def test_command_limits_enforced_on_update():
    n = 600
    t = np.arange(n) / FS
    c = np.zeros((n, 2))
    e = np.column_stack([2.0 * np.sin(2 * np.pi * 0.5 * t), 0.2 * np.sign(np.sin(2 * np.pi * 1.0 * t))])
    lim = CommandLimits(lower=[-0.5, -1.0], upper=[0.5, 1.0], rate=[np.inf, 1.0])
    up = ptype_update(c, e, gamma=1.0, fs=FS, cutoff_hz=None, order=2, lead=0, limits=lim)
    assert np.all(up.command >= lim.lower - 1e-15) and np.all(up.command <= lim.upper + 1e-15)
    assert np.all(np.abs(np.diff(up.command, axis=0)) <= lim.rate / FS + 1e-12)
    # joint 0 exceeds +-0.5 exactly where |2 sin| > 0.5
    assert up.n_range_clipped[0] == np.count_nonzero(np.abs(e[:, 0]) > 0.5)
    assert up.n_range_clipped[1] == 0 and up.n_rate_clipped[0] == 0
    assert up.n_rate_clipped[1] > 0  # the square wave jumps 0.4 in one sample, allowed 1/120
    assert up.n_clipped == up.n_range_clipped.sum() + up.n_rate_clipped.sum()


def test_limits_leave_feasible_command_alone_and_reject_bad_limits():
    c = np.linspace(0, 0.1, 100)[:, None]
    out = enforce_limits(c, CommandLimits(lower=[-1], upper=[1], rate=[100.0]), fs=FS)
    np.testing.assert_array_equal(out.command, c)
    assert out.n_clipped == 0
    with pytest.raises(ValueError, match="lower must be < upper"):
        CommandLimits(lower=[1.0], upper=[0.0], rate=[1.0])
    with pytest.raises(ValueError, match="shape"):
        enforce_limits(np.zeros((10, 3)), CommandLimits(lower=[0], upper=[1], rate=[1]), fs=FS)
