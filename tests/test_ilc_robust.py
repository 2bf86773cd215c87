"""The robust Q filter of seed 001 cases 2-3 (controllers/ilc/robust.py, section 8.2):
the bound |Q||1 - LG| < 1 where the model limits Q, the 30 Hz low-pass elsewhere."""
from __future__ import annotations

import numpy as np
from scipy import signal

from controllers.ilc.ql import butterworth_ba
from controllers.ilc.robust import one_minus_lg, robust_qbar

FS = 250.0
W = np.linspace(0, np.pi, 2048)
F = W * FS / (2 * np.pi)


def _q(b, a):
    return np.abs(signal.freqz(b, a, worN=W)[1]) ** 2


def test_robust_q_respects_bound_and_learns_to_30hz():
    """A lightly damped 11.5 Hz mode behind the 5-sample delay: |1 - LG| > 1 near it;
    Q keeps |Q||1 - LG| < 1 there and |Q| ~ 1 at low frequency."""
    wn, z = 2 * np.pi * 11.5, 0.03
    sysd = signal.cont2discrete(([wn * wn], [1, 2 * z * wn, wn * wn]), 1 / FS, method="zoh")
    b, a = np.ravel(sysd[0]), sysd[1]
    G_w = signal.freqz(np.concatenate([np.zeros(5), b]), a, worN=W)[1]
    olg = one_minus_lg(G_w, W, gamma=0.9, delta=5)
    assert olg.max() > 5.0                         # the model really limits Q
    Q = _q(*robust_qbar(G_w, W, gamma=0.9, delta=5, fs=FS, learn_up_to_hz=30.0, order=2,
                        kappa=0.9))
    assert (Q * olg).max() < 1.0
    assert np.all(Q[F < 3] > 0.9)
    near = np.abs(F - 11.5) < 1.0
    assert np.all(Q[near] * olg[near] < 0.95)      # capped at ~kappa, not at the low-pass


def test_robust_q_is_the_lowpass_where_the_model_allows():
    """G = q^-5 exactly (the delay L compensates, 10 % gain margin): |1 - LG| = 0.1, so
    the cap never acts and |Q| is the squared 30 Hz Butterworth, up to the FIR's error."""
    G_w = np.exp(-5j * W)
    assert np.allclose(one_minus_lg(G_w, W, gamma=0.9, delta=5), 0.1)
    Q = _q(*robust_qbar(G_w, W, gamma=0.9, delta=5, fs=FS, learn_up_to_hz=30.0, order=2,
                        kappa=0.9))
    B2 = _q(*butterworth_ba(FS, 30.0, 2))
    assert np.max(np.abs(Q - B2)) < 0.01
    assert abs(np.interp(30.0, F, Q) - 0.5) < 0.01     # -3 dB per pass: |B|^2 = 1/2


def test_one_minus_lg_matches_the_lifted_frequency_picture():
    """Same |1 - LG| as controllers.ilc.lifted.frequency_convergence for a model (3)."""
    import control

    from controllers.ilc.lifted import frequency_convergence
    G = control.tf([0.03527], [1, -0.9647, 0, 0, 0, 0], dt=1 / FS)
    b, a = butterworth_ba(FS, 10.0, 2)
    fc = frequency_convergence(G, gamma=0.9, delta=5, b=b, a=a, fs=FS, n_points=W.size)
    G_w = signal.freqz([0, 0, 0, 0, 0, 0.03527], [1, -0.9647, 0, 0, 0, 0], worN=W)[1]
    assert np.allclose(one_minus_lg(G_w, W, gamma=0.9, delta=5), fc.one_minus_lg, rtol=1e-12)
