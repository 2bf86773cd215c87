"""Identification of seed 000's joint model (eq. 2), its inversion, and the
ARX/OE fits of seed 001 (section 4)."""
import numpy as np
import pytest
from scipy import signal

from controllers.identification import (chirp, choreographed_reference, fit_sopdt, invert_sopdt,
                                        simulate_sopdt, step, step_delay, white_noise)

FS = 120.0  # command rate of seed 000, Hz
TRUE = dict(a2=0.0028, a1=0.075, a0=1.05, T=0.025)  # ~3 Hz joint, zeta ~0.7, 25 ms delay
NOISE = 0.002  # rad, potentiometer noise
FIT_OPTS = dict(max_delay_s=0.15, prefilter_hz=5.0, prefilter_order=4, fit_offset=False)


def true_joint(u, a2, a1, a0, T, up=10):
    """Independent reference: ZOH model on a 10x finer grid, integer fine-sample delay."""
    fsf = FS * up
    A = np.array([[0, 1], [-a0 / a2, -a1 / a2]])
    B = np.array([[0], [1 / a2]])
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, np.array([[1, 0]]), np.zeros((1, 1))), 1 / fsf, "zoh")
    uf = np.repeat(u, up)
    d = int(round(T * fsf))
    assert abs(d / fsf - T) < 1e-12
    ud = np.concatenate([np.full(d, uf[0]), uf])[: uf.size]
    _, y, _ = signal.dlsim((Ad, Bd, Cd, Dd, 1 / fsf), ud, x0=np.array([uf[0] / a0, 0.0]))
    return y[::up, 0]


def measure(u, seed):
    return true_joint(u, **TRUE) + NOISE * np.random.default_rng(seed).standard_normal(u.size)


@pytest.fixture(scope="module")
def white_fit():
    u = white_noise(int(60 * FS), FS, amplitude=0.1, offset=0.4, bandwidth_hz=10.0, seed=3)
    return fit_sopdt(u, measure(u, 11), FS, settle_s=0.0, **FIT_OPTS)


def test_simulator_matches_independent_fine_grid_model():
    u = white_noise(1200, FS, amplitude=0.1, offset=0.4, bandwidth_hz=10.0, seed=1)
    for T in (0.0, 0.0175, 0.0225, 0.025, 0.05):  # sub-sample and whole-sample delays
        ref = true_joint(u, **{**TRUE, "T": T})
        sim = simulate_sopdt(u, FS, **{**TRUE, "T": T}, offset=0.0)
        assert np.max(np.abs(sim - ref)) < 1e-10


def test_white_noise_recovers_constants_with_measurement_noise(white_fit):
    for k, v in TRUE.items():
        assert getattr(white_fit, k) == pytest.approx(v, rel=0.03), k
    assert white_fit.natural_frequency == pytest.approx(np.sqrt(1.05 / 0.0028), rel=0.02)
    assert white_fit.damping == pytest.approx(0.075 / (2 * np.sqrt(1.05 * 0.0028)), rel=0.03)
    assert white_fit.dc_gain == pytest.approx(1 / 1.05, rel=0.01)
    # the residual is the measurement noise, nothing systematic left
    assert white_fit.residual_rms == pytest.approx(NOISE, rel=0.1)


def test_chirp_within_ten_percent_of_white_noise(white_fit):
    u = chirp(int(60 * FS), FS, f0_hz=0.0, f1_hz=2.0, amplitude=0.15, offset=0.4)
    fit = fit_sopdt(u, measure(u, 12), FS, settle_s=0.0, **FIT_OPTS)
    for a, b in zip(fit.params, white_fit.params):
        assert a == pytest.approx(b, rel=0.10)


def test_step_delay_within_five_percent_of_white_noise(white_fit):
    u = step(int(6 * FS), FS, t_step=1.0, amplitude=0.2, offset=0.4)
    sd = step_delay(u, measure(u, 13), FS, threshold=0.1, **FIT_OPTS)
    assert sd.T == pytest.approx(white_fit.T, rel=0.05)
    # first departure is late for a second-order response, but by less than the rise
    assert white_fit.T < sd.T_departure < white_fit.T + 0.06


def test_offset_absorbs_a_constant_load():
    u = white_noise(int(40 * FS), FS, amplitude=0.1, offset=0.4, bandwidth_hz=10.0, seed=4)
    c = 0.05  # rad of command spent holding the load
    y = true_joint(u - c, **TRUE) + NOISE * np.random.default_rng(2).standard_normal(u.size)
    fit = fit_sopdt(u, y, FS, max_delay_s=0.15, prefilter_hz=5.0, prefilter_order=4, fit_offset=True,
                    settle_s=0.0)
    assert fit.offset == pytest.approx(c, rel=0.05)
    assert fit.a0 == pytest.approx(TRUE["a0"], rel=0.02)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="equal length"):
        fit_sopdt(np.zeros(100), np.zeros(99), FS, settle_s=0.0, **FIT_OPTS)
    with pytest.raises(ValueError, match="NaN"):
        fit_sopdt(np.full(100, np.nan), np.zeros(100), FS, settle_s=0.0, **FIT_OPTS)


def _smooth_motion(n, seed):
    rng = np.random.default_rng(seed)
    w = signal.sosfiltfilt(signal.butter(4, 1.0, fs=FS, output="sos"), rng.standard_normal(n))
    return 0.3 * w / np.std(w)


def test_forward_difference_leads_by_half_a_sample_central_does_not():
    t = np.arange(int(20 * FS)) / FS
    w = 2 * np.pi * 0.8
    mid = slice(240, -240)
    fwd = choreographed_reference(np.sin(w * t), FS, cutoff_hz=2.0, order=2, difference="forward")
    cen = choreographed_reference(np.sin(w * t), FS, cutoff_hz=2.0, order=2, difference="central")
    gain = 1 / (1 + (0.8 / 2.0) ** 4)  # |G|^2 of the two Butterworth passes
    assert np.max(np.abs(cen.vel[mid] - gain * w * np.cos(w * t[mid]))) < 2e-3 * w
    assert np.max(np.abs(fwd.vel[mid] - gain * w * np.cos(w * (t[mid] + 0.5 / FS)))) < 2e-3 * w
    assert np.max(np.abs(fwd.acc[mid] + gain * w ** 2 * np.sin(w * (t[mid] + 1.0 / FS)))) < 5e-3 * w ** 2


def test_model_inversion_start_tracks_better_than_playing_the_reference():
    # "choreographed" motion: the joint's response to a smooth manual command
    manual = _smooth_motion(int(30 * FS), seed=7)
    measured = true_joint(manual, **TRUE) + NOISE * np.random.default_rng(8).standard_normal(manual.size)
    ch = choreographed_reference(measured, FS, cutoff_hz=2.0, order=2, difference="central")
    fit_u = white_noise(int(60 * FS), FS, amplitude=0.1, offset=0.0, bandwidth_hz=10.0, seed=9)
    model = fit_sopdt(fit_u, measure(fit_u, 10), FS, settle_s=0.0, **FIT_OPTS)
    cmd = invert_sopdt(model, ch.pos, ch.vel, ch.acc, FS, extra_advance_s=0.5 / FS)
    mid = slice(120, -120)
    err_inv = np.sqrt(np.mean((true_joint(cmd, **TRUE) - ch.pos)[mid] ** 2))
    err_naive = np.sqrt(np.mean((true_joint(ch.pos, **TRUE) - ch.pos)[mid] ** 2))
    assert err_inv < 0.15 * err_naive
