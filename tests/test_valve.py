"""ValveController against eq. (1) of seed 000 section III-B computed in numpy."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the test helpers
from fmu_slave import FMICallException, Slave  # noqa: E402

VERSIONS = pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
H = 1e-3  # s, the 1 kHz low-level rate
PARAMS = {"K_theta": 35.0, "K_dtheta": 0.8, "K_F": 2e-4, "f_vel": 30.0, "v_max": 0.6}


def reference(theta, theta_c, force, h, K_theta, K_dtheta, K_F, f_vel, v_max):
    """Eq. (1) with the backward-difference velocity and the exact first-order filter.

    y_k = a*y_{k-1} + (1-a)*(theta_k - theta_{k-1})/h, a = exp(-2*pi*f_vel*h),
    theta_{-1} = theta_0, y_{-1} = 0.
    """
    a = np.exp(-2 * np.pi * f_vel * h)
    raw = np.diff(theta, prepend=theta[0]) / h
    y = np.empty_like(raw)
    prev = 0.0
    for k, r in enumerate(raw):
        prev = a * prev + (1 - a) * r
        y[k] = prev
    v = -K_theta * (theta - theta_c) - K_dtheta * y - K_F * force
    return np.clip(v, -v_max, v_max), y


def _simulate(path, theta, theta_c, force, params):
    s = Slave(path)
    try:
        s.set(**params, theta=theta[0], theta_c=theta_c[0], force=force[0])
        s.initialize()
        v, y = [], []
        for k in range(len(theta)):
            s.set(theta=theta[k], theta_c=theta_c[k], force=force[k])
            vk, yk = s.get("valve_cmd", "dtheta_f")
            v.append(vk)
            y.append(yk)
            s.step(H)
    finally:
        s.close()
    return np.array(v), np.array(y)


@VERSIONS
def test_equation_1_with_filtered_derivative(builtin_fmus, version):
    rng = np.random.default_rng(0)
    n = 1500
    t = np.arange(n) * H
    theta = 0.05 * np.sin(2 * np.pi * 1.3 * t) + 1e-4 * rng.standard_normal(n)  # rad, with sensor noise
    theta_c = 0.04 * np.sin(2 * np.pi * 1.3 * t + 0.6)
    force = 800.0 * np.cos(2 * np.pi * 0.7 * t)  # N
    v, y = _simulate(builtin_fmus["ValveController", version], theta, theta_c, force, PARAMS)
    v_ref, y_ref = reference(theta, theta_c, force, H, **PARAMS)
    assert np.max(np.abs(y - y_ref)) < 1e-12 * max(1.0, np.max(np.abs(y_ref)))
    assert np.max(np.abs(v - v_ref)) < 1e-12
    saturated = np.abs(v_ref) == PARAMS["v_max"]
    assert 0.05 < saturated.mean() < 0.95  # both regimes were exercised
    assert np.all(np.abs(v) <= PARAMS["v_max"])


@VERSIONS
def test_filtered_velocity_tracks_a_ramp(builtin_fmus, version):
    """For theta = w*t the filtered velocity converges to w (first-order lag, tau = 1/(2 pi f_vel))."""
    w = 0.7  # rad/s
    n = 400
    theta = w * np.arange(n) * H
    zeros = np.zeros(n)
    _, y = _simulate(builtin_fmus["ValveController", version], theta, zeros, zeros, PARAMS)
    tau = 1 / (2 * np.pi * PARAMS["f_vel"])
    k = np.arange(n)
    # exact: y_k = w*(1 - a^k) for k >= 1 (first sample has no difference yet)
    expected = np.where(k >= 1, w * (1 - np.exp(-(k) * H / tau)), 0.0)
    assert np.max(np.abs(y - expected)) < 1e-12
    assert y[-1] == pytest.approx(w, rel=1e-6)


@pytest.mark.parametrize("param,value", [("K_theta", -1.0), ("K_dtheta", -0.1), ("K_F", -1e-5),
                                         ("f_vel", 0.0), ("v_max", 0.0), ("v_max", -1.0)])
@VERSIONS
def test_invalid_parameters(builtin_fmus, version, param, value):
    s = Slave(builtin_fmus["ValveController", version])
    try:
        s.set(**{param: value})
        s.enter_init()
        with pytest.raises(FMICallException):
            s.exit_init()
        assert f"ValveController: parameter {param} = " in s.log_text
    finally:
        s.close()
