"""Lifted (matrix) analysis of ILC, seed 001 eq. (11)-(17), and its
frequency-domain counterpart (Fig. 19, 23).

A discrete LTI system over N samples is the lower-triangular Toeplitz matrix
of its pulse response (eq. 12). The ILC system (13)-(15) is stable iff
``rho(Q (I - L (F_u + F_y T_uy))) < 1`` (16) and converges monotonically in
the 2-norm if the largest singular value is < 1 (17). For long records and
time-invariant filters the singular value tends to
``sup_w |Q(e^iw) (1 - L(e^iw) G(e^iw))|``, ``G = F_u + F_y T_uy``.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal
from scipy.sparse.linalg import ArpackNoConvergence, svds


def _loaded_control():
    """python-control if it is imported, else None. A control.TransferFunction can only
    come from a loaded python-control, so the type check never needs to import it
    (0.9 s with the matplotlib it pulls in: every worker and CLI start paid it)."""
    return sys.modules.get("control")


def as_ba(system) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients ``(b, a)`` in powers of ``q^-1`` of a discrete SISO system.

    Parameters
    ----------
    system : control.TransferFunction, control.StateSpace, scipy.signal.dlti or (b, a)
        Discrete-time, single-input single-output. A tuple is taken as
        ``lfilter`` coefficients already.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Numerator and denominator of equal length, ``a[0] != 0``.
    """
    if isinstance(system, tuple) and len(system) == 2:
        b, a = (np.atleast_1d(np.asarray(x, dtype=float)) for x in system)
        return b, a
    control = _loaded_control()
    if control is not None and isinstance(system, (control.TransferFunction, control.StateSpace)):
        if system.isctime(strict=True):
            raise ValueError("system must be discrete-time (dt > 0 or True); got a continuous-time model")
        if not system.issiso():
            raise ValueError(f"system must be SISO; got {system.ninputs} inputs, {system.noutputs} outputs")
        tf = control.tf(system) if isinstance(system, control.StateSpace) else system
        num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    elif isinstance(system, signal.dlti):
        tf = system.to_tf()
        num = np.atleast_1d(np.asarray(tf.num, dtype=float)).ravel()
        den = np.atleast_1d(np.asarray(tf.den, dtype=float)).ravel()
    else:
        raise TypeError("system must be a control.TransferFunction/StateSpace, a scipy.signal.dlti or a "
                        f"(b, a) tuple; got {type(system).__name__}")
    if num.size > den.size:
        raise ValueError("system is not proper (numerator degree above denominator degree)")
    # descending powers of z, padded to equal length = powers of z^-1
    num = np.concatenate([np.zeros(den.size - num.size), num])
    return num, den


def pulse_response(system, n: int) -> np.ndarray:
    """First ``n`` pulse-response coefficients g(0..n-1) of a discrete system.

    Parameters
    ----------
    system : control / scipy system, (b, a) tuple, or 1-D array
        An array is taken as the pulse response itself (truncated or
        zero-padded to ``n``).
    n : int
        Number of samples.

    Returns
    -------
    numpy.ndarray
        Shape (n,), unit of output per unit of input.
    """
    if isinstance(system, np.ndarray) and system.ndim == 1:
        return np.concatenate([system, np.zeros(max(0, n - system.size))])[:n].astype(float)
    b, a = as_ba(system)
    imp = np.zeros(n)
    imp[0] = 1.0
    return signal.lfilter(b, a, imp)


def toeplitz_matrix(system, n: int) -> np.ndarray:
    """Lifted matrix of eq. (12): lower-triangular Toeplitz of the pulse response.

    Parameters
    ----------
    system : control / scipy system, (b, a) tuple, or 1-D pulse response
        Discrete SISO system at the ILC sample rate.
    n : int
        Number of samples N.

    Returns
    -------
    numpy.ndarray
        Shape (n, n); ``y = T u`` for zero initial state.

    Examples
    --------
    >>> import control
    >>> G = control.tf([0.5], [1, -0.5], dt=0.004)
    >>> toeplitz_matrix(G, 3).tolist()
    [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.25, 0.5, 0.0]]
    """
    h = pulse_response(system, n)
    return linalg.toeplitz(h, np.zeros(n))


def operator_matrix(func, n: int) -> np.ndarray:
    """Lifted matrix of any linear operation on an N-sample signal, column by column.

    For operations that are linear but not Toeplitz, such as the zero-phase
    filters of the complementary estimate (23) or ``filtfilt`` with its end
    padding, which enter ``F_u``, ``F_y`` of eq. (15).

    Parameters
    ----------
    func : callable
        ``func(x) -> y`` for ``x`` of shape (n,); must be linear.
    n : int
        Number of samples.

    Returns
    -------
    numpy.ndarray
        (n, n) matrix ``A`` with ``A @ x == func(x)``.

    Examples
    --------
    >>> import numpy as np
    >>> operator_matrix(lambda x: np.cumsum(x), 3).tolist()
    [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]
    """
    eye = np.eye(n)
    cols = [np.asarray(func(eye[:, k]), dtype=float) for k in range(n)]
    if any(c.shape != (n,) for c in cols):
        raise ValueError(f"func must map an ({n},) signal to an ({n},) signal")
    return np.column_stack(cols)


def _as_matrix(x, n: int) -> np.ndarray:
    if np.isscalar(x):
        return float(x) * np.eye(n)
    x = np.asarray(x, dtype=float)
    if x.shape != (n, n):
        raise ValueError(f"expected a scalar or an ({n}, {n}) matrix, got shape {x.shape}")
    return x


def iteration_matrix(Q: np.ndarray, L: np.ndarray, *, Tuy, Fu, Fy) -> np.ndarray:
    """``Q (I - L (F_u + F_y T_uy))``, the matrix of eq. (16)-(17).

    Parameters
    ----------
    Q, L : numpy.ndarray
        Lifted ILC filters, (N, N) (see :class:`controllers.ilc.ql.QLFilter`).
    Tuy : numpy.ndarray or float
        Lifted system from ILC input to measurement y, eq. (13).
    Fu, Fy : numpy.ndarray or float
        Lifted estimator filters of eq. (15); a scalar c means c*I (case 1 of
        seed 001: ``Fu = 0``, ``Fy = 1``).

    Returns
    -------
    numpy.ndarray
        (N, N) iteration matrix.
    """
    n = Q.shape[0]
    G = _as_matrix(Fu, n) + _as_matrix(Fy, n) @ _as_matrix(Tuy, n)
    return Q @ (np.eye(n) - L @ G)


@dataclass(frozen=True)
class LiftedConvergence:
    """Stability and monotone-convergence measures of an ILC iteration matrix.

    Attributes
    ----------
    spectral_radius : float
        rho of eq. (16); < 1 means stable.
    max_singular_value : float
        sigma-bar of eq. (17); < 1 means monotone convergence in the 2-norm.
    n : int
        Number of samples N of the lifted description.
    """

    spectral_radius: float
    max_singular_value: float
    n: int

    @property
    def stable(self) -> bool:
        """Eq. (16) holds."""
        return self.spectral_radius < 1.0

    @property
    def monotone(self) -> bool:
        """Eq. (17) holds."""
        return self.max_singular_value < 1.0


def convergence(M: np.ndarray) -> LiftedConvergence:
    """Spectral radius (16) and largest singular value (17) of an iteration matrix.

    Parameters
    ----------
    M : numpy.ndarray
        Iteration matrix, (N, N), dimensionless.

    Returns
    -------
    LiftedConvergence

    Examples
    --------
    >>> import numpy as np
    >>> c = convergence(np.array([[0.5, 0.0], [1.0, 0.5]]))
    >>> round(c.spectral_radius, 3), round(c.max_singular_value, 3), c.stable, c.monotone
    (0.5, 1.207, True, False)
    """
    M = np.asarray(M, dtype=float)
    return LiftedConvergence(spectral_radius(M), max_singular_value(M), M.shape[0])


def spectral_radius(M: np.ndarray) -> float:
    """Largest eigenvalue magnitude of a square matrix (dense LAPACK; ARPACK
    does not converge on these highly non-normal matrices).

    Parameters
    ----------
    M : numpy.ndarray
        (N, N) matrix.

    Returns
    -------
    float
        rho(M).
    """
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(M, dtype=float)))))


def max_singular_value(M: np.ndarray) -> float:
    """Largest singular value (matrix 2-norm).

    Parameters
    ----------
    M : numpy.ndarray
        (N, N) matrix.

    Returns
    -------
    float
        sigma-bar(M); ARPACK (``svds``) for large N, dense SVD otherwise or
        if ARPACK fails.
    """
    M = np.asarray(M, dtype=float)
    if min(M.shape) > 200:
        try:
            # A fixed start vector: ARPACK's random one makes sigma-bar vary in
            # the last bits from call to call, and reruns must be bit-identical.
            v0 = np.ones(min(M.shape)) / np.sqrt(min(M.shape))
            return float(svds(M, k=1, v0=v0, return_singular_vectors=False, tol=1e-10)[0])
        except ArpackNoConvergence:
            pass
    return float(np.linalg.norm(M, 2))


@dataclass(frozen=True)
class FrequencyConvergence:
    """Frequency-domain picture of the ILC iteration (seed 001, Fig. 19 and 23).

    Attributes
    ----------
    freq_hz : numpy.ndarray
        Frequency grid, Hz, up to Nyquist.
    q_magnitude : numpy.ndarray
        ``|Q(e^iw)| = |Qbar(e^iw)|^2`` of the forward-backward filter.
    qbar_inverse : numpy.ndarray
        ``|Qbar(e^iw)|^-1`` as plotted in Fig. 19/23.
    one_minus_lg : numpy.ndarray
        ``|1 - L(e^iw) G(e^iw)|``.
    product : numpy.ndarray
        ``|Q(e^iw)| * |1 - L(e^iw) G(e^iw)|``; < 1 everywhere is the
        frequency-domain condition for monotone convergence (long records).
    """

    freq_hz: np.ndarray
    q_magnitude: np.ndarray
    qbar_inverse: np.ndarray
    one_minus_lg: np.ndarray
    product: np.ndarray

    @property
    def sup(self) -> float:
        """Peak of ``product`` over the grid, dimensionless."""
        return float(np.max(self.product))


def frequency_convergence(G, *, gamma: float, delta: int, b: np.ndarray, a: np.ndarray, fs: float,
                          n_points: int) -> FrequencyConvergence:
    """``|Q (1 - L G)|`` over frequency for ``L = gamma q^delta`` and ``Q = Qbar^T Qbar``.

    Parameters
    ----------
    G : control / scipy system or (b, a) tuple
        ``F_u + F_y T_uy`` as one discrete SISO system (python-control
        arithmetic builds it: ``Fu + Fy * Tuy``).
    gamma : float
        Learning gain, dimensionless.
    delta : int
        Forward shift of L, samples.
    b, a : numpy.ndarray
        ``Qbar`` coefficients in powers of ``q^-1``.
    fs : float
        Sample rate, Hz.
    n_points : int
        Number of frequencies from 0 to Nyquist.

    Returns
    -------
    FrequencyConvergence

    Notes
    -----
    For a Toeplitz operator the 2-norm tends to the peak of the symbol as N
    grows; the end hold of eq. (18) and the weighting ``Q_w <= 1`` are
    finite-rank or contractive perturbations that do not raise it much.

    Examples
    --------
    >>> import control
    >>> from controllers.ilc.ql import butterworth_ba
    >>> G = control.tf([0.03527], [1, -0.9647, 0, 0, 0, 0], dt=0.004)
    >>> b, a = butterworth_ba(250.0, 10.0, 2)
    >>> fc = frequency_convergence(G, gamma=0.9, delta=5, b=b, a=a, fs=250.0, n_points=2048)
    >>> round(float(fc.product[0]), 3)
    0.101
    """
    gb, ga = as_ba(G)
    w = np.linspace(0.0, np.pi, int(n_points))
    _, Gw = signal.freqz(gb, ga, worN=w)
    _, Qb = signal.freqz(b, a, worN=w)
    Lw = gamma * np.exp(1j * w * delta)
    qm = np.abs(Qb) ** 2
    olg = np.abs(1.0 - Lw * Gw)
    with np.errstate(divide="ignore"):
        qinv = 1.0 / np.abs(Qb)
    return FrequencyConvergence(w * fs / (2 * np.pi), qm, qinv, olg, qm * olg)
