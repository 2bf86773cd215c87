"""The Q/L ILC update of seed 001, section 5: ``u(k+1) = Q (u(k) + L eps(k))``.

* ``L = gamma * q^delta`` (section 5.1): a gain and a forward time shift by
  ``delta`` samples; past the end of the record the last error sample is held,
  which is the matrix of eq. (18).
* ``Q = Q_w * Qbar^T Qbar`` (eq. 19-22): a causal Butterworth ``Qbar`` run
  forward and then backward (zero phase), followed by the time weighting
  ``Q_w`` that is zero on the lead-in/lead-out and rises along a Tukey
  window between (eq. 20-21).

The filtering here starts both passes from rest (zero initial state), so the
operation equals the lifted matrix ``Qbar^T Qbar`` to rounding error; unlike
MATLAB's ``filtfilt`` there is no end padding. Ends do not matter in use:
``Q_w`` is zero there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from controllers.ilc.ptype import lead_shift


def butterworth_ba(fs: float, cutoff_hz: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Causal Butterworth low-pass ``Qbar`` as transfer-function coefficients.

    Parameters
    ----------
    fs : float
        Sample rate, Hz (250 Hz in seed 001).
    cutoff_hz : float
        Cutoff, Hz, in (0, fs/2).
    order : int
        Filter order.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``b, a`` in powers of ``q^-1``.
    """
    if not 0 < cutoff_hz < fs / 2:
        raise ValueError(f"cutoff_hz must lie in (0, fs/2) = (0, {fs / 2:g}) Hz, got {cutoff_hz!r}")
    if int(order) != order or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    return signal.butter(int(order), cutoff_hz, btype="low", fs=fs)


def forward_backward(x: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Apply ``Qbar^T Qbar`` (eq. 19): filter forward, then backward, both from rest.

    Parameters
    ----------
    x : numpy.ndarray
        Signal, time along axis 0, any unit.
    b, a : numpy.ndarray
        Coefficients of ``Qbar`` in powers of ``q^-1``.

    Returns
    -------
    numpy.ndarray
        Zero-phase filtered signal, same shape and unit.

    Examples
    --------
    >>> import numpy as np
    >>> b, a = butterworth_ba(250.0, 10.0, 2)
    >>> x = np.random.default_rng(0).standard_normal(50)
    >>> bool(np.allclose(forward_backward(x, b, a), forward_backward_matrix(50, b, a) @ x))
    True
    """
    x = np.asarray(x, dtype=float)
    y = signal.lfilter(b, a, x, axis=0)
    return signal.lfilter(b, a, y[::-1], axis=0)[::-1]


def forward_backward_matrix(n: int, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Lifted ``Qbar^T Qbar`` of eq. (19), shape (n, n).

    Parameters
    ----------
    n : int
        Number of samples.
    b, a : numpy.ndarray
        Coefficients of ``Qbar`` in powers of ``q^-1``.

    Returns
    -------
    numpy.ndarray
        Symmetric (n, n) matrix.
    """
    imp = np.zeros(n)
    imp[0] = 1.0
    h = signal.lfilter(b, a, imp)
    Qb = _lower_toeplitz(h)
    return Qb.T @ Qb


def _lower_toeplitz(h: np.ndarray) -> np.ndarray:
    return linalg.toeplitz(h, np.zeros_like(h))


def tukey_ramp(r: int, alpha: float) -> np.ndarray:
    """Rising half of a Tukey window: the weighting vector ``w`` of eq. (20).

    Parameters
    ----------
    r : int
        Number of samples of the ramp (100 in seed 001).
    alpha : float
        Tukey taper fraction (0.95 in seed 001), dimensionless.

    Returns
    -------
    numpy.ndarray
        First ``r`` samples of MATLAB's ``tukeywin(2*r, alpha)``, shape (r,),
        from 0 rising to (about) 1.

    Examples
    --------
    >>> w = tukey_ramp(100, 0.95)
    >>> float(w[0]), round(float(w[-1]), 6)
    (0.0, 1.0)
    """
    if int(r) != r or r < 1:
        raise ValueError(f"r must be an integer >= 1, got {r!r}")
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha!r}")
    return signal.windows.tukey(2 * int(r), alpha, sym=True)[: int(r)]


def lead_weighting(n: int, *, s: int, e: int, r: int, alpha: float) -> np.ndarray:
    """Diagonal of the time weighting ``Q_w`` of eq. (21).

    Parameters
    ----------
    n : int
        Total number of samples N of the ILC signal.
    s : int
        Samples of lead-in before the ramp starts (weight 0).
    e : int
        Samples of lead-out after the ramp ends (weight 0).
    r : int
        Samples of each Tukey ramp.
    alpha : float
        Tukey taper fraction, dimensionless.

    Returns
    -------
    numpy.ndarray
        ``(0 x s, w_1..w_r, 1 x l, w_r..w_1, 0 x e)``, shape (n,), with
        ``l = n - s - e - 2r`` samples fully learned.

    Notes
    -----
    Seed 001, eq. (20)-(21); section 7: ``w`` from ``tukeywin(2*r, 0.95)``,
    r = 100. The text does not say whether the lead-out ramp is ``w``
    reversed; (21) as extracted shows ``w_r..w_1``, i.e. the mirror image.

    Examples
    --------
    >>> w = lead_weighting(10, s=2, e=1, r=2, alpha=1.0)
    >>> w.round(2).tolist()
    [0.0, 0.0, 0.0, 0.75, 1.0, 1.0, 1.0, 0.75, 0.0, 0.0]
    """
    for name, v in (("n", n), ("s", s), ("e", e)):
        if int(v) != v or v < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    w = tukey_ramp(r, alpha)
    l_ = n - s - e - 2 * r
    if l_ < 0:
        raise ValueError(f"n = {n} is too short for s = {s}, e = {e} and two ramps of r = {r}")
    return np.concatenate([np.zeros(s), w, np.ones(l_), w[::-1], np.zeros(e)])


def shift_matrix(n: int, gamma: float, delta: int) -> np.ndarray:
    """Lifted ``L = gamma q^delta`` with the end hold of eq. (18), shape (n, n).

    Parameters
    ----------
    n : int
        Number of samples.
    gamma : float
        Learning gain, dimensionless.
    delta : int
        Forward shift, samples.

    Returns
    -------
    numpy.ndarray
        Row t has ``gamma`` in column ``min(t + delta, n - 1)``.
    """
    L = np.zeros((n, n))
    L[np.arange(n), np.minimum(np.arange(n) + int(delta), n - 1)] = gamma
    return L


@dataclass(frozen=True)
class QLFilter:
    """The ILC filters of seed 001 eq. (8): ``L = gamma q^delta``, ``Q = Q_w Qbar^T Qbar``.

    Parameters
    ----------
    gamma : float
        Learning gain, dimensionless (0.9 in the paper).
    delta : int
        Time shift, samples (5 in the paper: the IRC5 delay).
    b, a : numpy.ndarray
        Causal ``Qbar`` in powers of ``q^-1`` (see :func:`butterworth_ba`).
    weights : numpy.ndarray
        Diagonal of ``Q_w`` (see :func:`lead_weighting`), shape (N,).

    Examples
    --------
    >>> import numpy as np
    >>> b, a = butterworth_ba(250.0, 10.0, 2)
    >>> f = QLFilter(gamma=0.9, delta=5, b=b, a=a, weights=lead_weighting(400, s=20, e=20, r=100, alpha=0.95))
    >>> u1 = f.update(np.zeros(400), np.ones(400) * 1e-3)
    >>> Q, L = f.matrices()
    >>> bool(np.allclose(u1, Q @ (L @ (np.ones(400) * 1e-3))))
    True
    """

    gamma: float
    delta: int
    b: np.ndarray
    a: np.ndarray
    weights: np.ndarray

    def __post_init__(self):
        if int(self.delta) != self.delta or self.delta < 0:
            raise ValueError(f"delta must be a non-negative integer number of samples, got {self.delta!r}")
        object.__setattr__(self, "weights", np.asarray(self.weights, dtype=float))

    @property
    def n(self) -> int:
        """Signal length N the weighting was built for, samples."""
        return int(self.weights.size)

    def update(self, u: np.ndarray, eps: np.ndarray) -> np.ndarray:
        """``u(k+1) = Q (u(k) + L eps(k))``, eq. (8)/(14).

        Parameters
        ----------
        u : numpy.ndarray
            ILC signal of iteration k, shape (N,) or (N, n_axes), rad or m.
        eps : numpy.ndarray
            Error used for learning, eq. (9), same shape and unit.

        Returns
        -------
        numpy.ndarray
            ILC signal of iteration k+1, same shape.
        """
        u = np.asarray(u, dtype=float)
        eps = np.asarray(eps, dtype=float)
        if u.shape != eps.shape or u.shape[0] != self.n:
            raise ValueError(f"u and eps must both have {self.n} samples along axis 0 (the weighting's "
                             f"length); got {u.shape} and {eps.shape}")
        v = u + self.gamma * lead_shift(eps, self.delta)
        w = self.weights if u.ndim == 1 else self.weights[:, None]
        return w * forward_backward(v, self.b, self.a)

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Lifted ``Q`` (eq. 22) and ``L`` (eq. 18), each (N, N)."""
        Q = self.weights[:, None] * forward_backward_matrix(self.n, self.b, self.a)
        return Q, shift_matrix(self.n, self.gamma, self.delta)
