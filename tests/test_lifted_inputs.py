"""controllers/ilc/lifted.py (seed 001 eq. (12)-(17), Fig. 19/23): the system types it
reads and the ones it refuses, with their messages; pulse responses given as arrays;
the stability/monotonicity flags at their boundary; the frequency-domain curves of
``frequency_convergence`` against formulas written out here. Written for the
mutation run of lifted.py (tests/mutation/run.py lifted)."""
import re

import control
import numpy as np
import pytest
from scipy import signal

from controllers.ilc.lifted import (LiftedConvergence, as_ba, convergence, frequency_convergence,
                                    iteration_matrix, max_singular_value, operator_matrix, pulse_response,
                                    spectral_radius, toeplitz_matrix)

FS = 250.0  # Hz, seed 001
DT = 1 / FS


def raises_exactly(exc, message):
    return pytest.raises(exc, match="^" + re.escape(message) + "$")


def test_as_ba_of_each_system_type_pads_the_numerator():
    """0.5 q^-1 / (1 - 0.5 q^-1) written four ways; the numerator of z-powers is front-padded
    to the denominator's length (0.5/(z - 0.5) -> b = [0, 0.5]). Exact: the values are copied."""
    want_b, want_a = [0.0, 0.5], [1.0, -0.5]
    for sys in (control.tf([0.5], [1, -0.5], dt=DT), control.tf([0.5], [1, -0.5], dt=True),
                signal.dlti([0.5], [1, -0.5], dt=DT)):
        b, a = as_ba(sys)
        assert b.tolist() == want_b and a.tolist() == want_a and b.dtype == a.dtype == np.float64
    b, a = as_ba(control.ss(control.tf([0.5], [1, -0.5], dt=DT)))
    np.testing.assert_allclose(b, want_b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a, want_a, rtol=0, atol=1e-15)
    b, a = as_ba(([0, 1], [1, -0.25]))        # a tuple is taken as lfilter coefficients, as floats
    assert b.tolist() == [0.0, 1.0] and a.tolist() == [1.0, -0.25] and b.dtype == np.float64
    b, a = as_ba((2, 1))                      # scalars become 1-element arrays
    assert b.tolist() == [2.0] and a.tolist() == [1.0]
    b, a = as_ba(control.tf([1, 0.5], [1, -0.5], dt=DT))   # biproper: no padding
    assert b.tolist() == [1.0, 0.5]


def test_as_ba_refusals():
    with raises_exactly(ValueError, "system must be discrete-time (dt > 0 or True); got a continuous-time model"):
        as_ba(control.tf([1], [1, 1]))
    mimo = control.ss(np.eye(2) * 0.5, np.eye(2), np.eye(2), np.zeros((2, 2)), dt=DT)
    with raises_exactly(ValueError, "system must be SISO; got 2 inputs, 2 outputs"):
        as_ba(mimo)
    with raises_exactly(ValueError, "system is not proper (numerator degree above denominator degree)"):
        as_ba(signal.dlti([1, 0, 0], [1, -0.5], dt=DT))
    for bad in ([0.5, 1.0], "G", (1, 2, 3)):
        with raises_exactly(TypeError, "system must be a control.TransferFunction/StateSpace, a scipy.signal.dlti "
                                       f"or a (b, a) tuple; got {type(bad).__name__}"):
            as_ba(bad)


def test_pulse_response_of_an_array_is_truncated_or_zero_padded():
    g = np.array([0, 1, 2, 3])
    r = pulse_response(g, 6)
    assert r.tolist() == [0.0, 1.0, 2.0, 3.0, 0.0, 0.0] and r.dtype == np.float64
    assert pulse_response(g, 2).tolist() == [0.0, 1.0]
    assert pulse_response(g, 4).tolist() == [0.0, 1.0, 2.0, 3.0]
    # the Toeplitz matrix of a given pulse response: g on the first column, zeros above
    T = toeplitz_matrix(np.array([1.0, 0.5]), 3)
    assert T.tolist() == [[1.0, 0.0, 0.0], [0.5, 1.0, 0.0], [0.0, 0.5, 1.0]]
    # of a system: the impulse response from scipy's dimpulse (an independent state-space run)
    _, (h,) = signal.dimpulse(([0.02, 0.01], [1, -1.5, 0.7], DT), n=20)
    np.testing.assert_allclose(pulse_response(control.tf([0.02, 0.01], [1, -1.5, 0.7], dt=DT), 20), h[:, 0],
                               rtol=0, atol=1e-14)   # rounding of 20 recursions of O(1) numbers


def test_operator_matrix_and_scalar_or_matrix_filters_refuse_wrong_shapes():
    with raises_exactly(ValueError, "func must map an (4,) signal to an (4,) signal"):
        operator_matrix(lambda x: x[:-1], 4)
    assert operator_matrix(lambda x: [int(v) for v in 2 * x], 2).dtype == np.float64   # lists are floats
    Q, L = np.eye(3), np.eye(3)
    with raises_exactly(ValueError, "expected a scalar or an (3, 3) matrix, got shape (2, 2)"):
        iteration_matrix(Q, L, Tuy=np.eye(2), Fu=0.0, Fy=1.0)
    # a scalar c is c*I; an integer matrix is taken as float
    M = iteration_matrix(Q, L, Tuy=2, Fu=1, Fy=np.eye(3, dtype=int))
    np.testing.assert_array_equal(M, -2.0 * np.eye(3))     # I - (1 + 2) I


def test_stable_and_monotone_are_strict_inequalities():
    """Eq. (16)/(17) are strict: rho = 1 or sigma-bar = 1 is neither stable nor monotone."""
    c = LiftedConvergence(spectral_radius=1.0, max_singular_value=1.0, n=3)
    assert not c.stable and not c.monotone
    c = LiftedConvergence(spectral_radius=np.nextafter(1.0, 0), max_singular_value=np.nextafter(1.0, 0), n=3)
    assert c.stable and c.monotone
    c = convergence([[0.0, 2.0], [0.0, 0.0]])     # nilpotent: rho 0, sigma-bar 2; a list is accepted
    assert (c.spectral_radius, c.max_singular_value, c.n) == (0.0, 2.0, 2) and c.stable and not c.monotone
    assert spectral_radius([[0, -3], [3, 0]]) == pytest.approx(3.0, rel=1e-15)   # complex pair +-3i


def test_max_singular_value_paths_agree_at_the_switch():
    """Dense SVD up to 200 x 200, ARPACK above; both give the 2-norm (1e-12 relative: svds tol 1e-10 on
    a well-separated top singular value, measured 1e-15), for a matrix with a known sigma-bar."""
    rng = np.random.default_rng(5)
    for n in (200, 201, 260):
        U, _ = np.linalg.qr(rng.standard_normal((n, n)))
        V, _ = np.linalg.qr(rng.standard_normal((n, n)))
        s = np.linspace(0.1, 1.0, n)
        s[0] = 3.0                     # sigma-bar 3, next 1.0
        M = (U * s) @ V.T
        assert max_singular_value(M) == pytest.approx(3.0, rel=1e-12)
    assert max_singular_value([[0, 2], [0, 0]]) == 2.0


def test_frequency_convergence_curves_against_formulas():
    """Fig. 19/23 curves for G = 0.05 q^-1 / (1 - 0.9 q^-1), L = 0.7 q^3, Qbar = 2nd-order
    Butterworth at 10 Hz: each curve recomputed from z = e^{iw} here; 1e-12: rounding."""
    from controllers.ilc.ql import butterworth_ba
    b, a = butterworth_ba(FS, 10.0, 2)
    G = control.tf([0.05], [1, -0.9], dt=DT)
    fc = frequency_convergence(G, gamma=0.7, delta=3, b=b, a=a, fs=FS, n_points=513)
    w = np.linspace(0, np.pi, 513)
    z = np.exp(1j * w)
    Gw = 0.05 / (z - 0.9)
    Qb = np.polyval(b[::-1], 1 / z) / np.polyval(a[::-1], 1 / z)
    np.testing.assert_allclose(fc.freq_hz, w * FS / (2 * np.pi), rtol=1e-15, atol=0)
    assert fc.freq_hz.size == 513 and fc.freq_hz[-1] == pytest.approx(FS / 2, rel=1e-15)
    np.testing.assert_allclose(fc.q_magnitude, np.abs(Qb) ** 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fc.one_minus_lg, np.abs(1 - 0.7 * z ** 3 * Gw), rtol=1e-12)
    np.testing.assert_allclose(fc.product, np.abs(Qb) ** 2 * np.abs(1 - 0.7 * z ** 3 * Gw), rtol=1e-12, atol=1e-15)
    assert fc.qbar_inverse[-1] > 1e12                         # Butterworth zero at Nyquist (|Qbar| ~ rounding)
    np.testing.assert_allclose(fc.qbar_inverse[:-1], 1 / np.abs(Qb[:-1]), rtol=1e-9)   # 1e-9: near-zero |Qb|
    assert fc.sup == float(np.max(fc.product)) and isinstance(fc.sup, float)
    assert fc.sup == pytest.approx(np.max(np.abs(Qb) ** 2 * np.abs(1 - 0.7 * z ** 3 * Gw)), rel=1e-12)
    # a float number of points is taken as an integer
    assert frequency_convergence(G, gamma=0.7, delta=3, b=b, a=a, fs=FS, n_points=9.0).freq_hz.size == 9


def test_an_unspecified_timebase_counts_as_discrete_and_integer_coefficients_as_float():
    """python-control's dt = None ("unspecified") is not continuous (isctime strict): accepted;
    integer coefficients come back as float arrays, as from every other system type."""
    b, a = as_ba(control.tf([0.5], [1, -0.5], dt=None))
    assert b.tolist() == [0.0, 0.5] and a.tolist() == [1.0, -0.5]
    b, a = as_ba(control.tf([1, 0], [2, 1], dt=DT))        # stored as int64 by python-control
    assert b.dtype == a.dtype == np.float64 and b.tolist() == [1.0, 0.0] and a.tolist() == [2.0, 1.0]


def test_max_singular_value_switches_to_arpack_above_200_exactly():
    """Up to 200 x 200 the dense 2-norm (LAPACK), bit for bit; from 201 ARPACK with the fixed
    start vector ones/sqrt(n) and tol 1e-10, bit for bit (what the reruns' bit-identity rests on)."""
    from scipy.sparse.linalg import svds
    rng = np.random.default_rng(8)
    M = rng.standard_normal((200, 200))
    assert max_singular_value(M) == float(np.linalg.norm(M, 2))
    M = rng.standard_normal((201, 201))
    v0 = np.ones(201) / np.sqrt(201)
    assert max_singular_value(M) == float(svds(M, k=1, v0=v0, return_singular_vectors=False, tol=1e-10)[0])


def test_a_qbar_zero_on_the_grid_gives_an_infinite_inverse_without_a_warning():
    """Qbar = 1 - q^-1 (a difference, zero at DC) is exactly 0 at w = 0 (e^{-i0} = 1 exactly):
    |Qbar|^-1 is inf there, by the module's choice silently (Fig. 19/23 plot it as an
    unbounded curve); a RuntimeWarning would fail here. Elsewhere |Qbar| = 2 |sin(w/2)|
    (written out), to 1e-12 relative (rounding of freqz near DC)."""
    import warnings
    G = control.tf([0.05], [1, -0.9], dt=DT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fc = frequency_convergence(G, gamma=0.7, delta=3, b=np.array([1.0, -1.0]), a=np.array([1.0]),
                                   fs=FS, n_points=65)
    w = np.linspace(0, np.pi, 65)
    assert fc.qbar_inverse[0] == np.inf and fc.q_magnitude[0] == 0.0
    np.testing.assert_allclose(fc.qbar_inverse[1:], 1 / (2 * np.sin(w[1:] / 2)), rtol=1e-12)


def test_a_worker_start_does_not_import_python_control():
    """Every study module and the engine load without python-control (and the matplotlib
    it imports): 0.6-1.2 CPU-s of each sweep worker's start (bench/bench_sweep.py). The
    type check in ``as_ba`` reads it from sys.modules instead; a control model passed in
    still works (the test above)."""
    import subprocess
    import sys
    code = ("import sys; from orchestrator.scenario import registry; "
            "import orchestrator.campaigns.campaign, orchestrator.running.engine; "
            "registry.discover(studies=True); "
            "print(sorted(m for m in ('control', 'matplotlib.pyplot') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "[]"
