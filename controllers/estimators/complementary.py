"""Complementary filter of seed 001, eq. (23):

``z_hat = G(q) z_kin + (1 - G(q)) z_acc``

``z_kin``: tool position from the motor angles through the forward
kinematics, good at low frequency; ``z_acc``: the accelerometer integrated
twice, good at high frequency. ``G`` is a second-order Butterworth low-pass
run forward and backward (MATLAB ``filtfilt``), cutoffs 4.5 Hz in x and
2.625 Hz in y (eq. 24), applied off line between trials.

Accelerometer offset. A constant offset integrates to a parabola. The
high-pass ``1 - |G|^2`` behaves like ``(w/wc)^4`` near DC, so in the interior
of the record it removes polynomials up to degree three, i.e. the parabola
and the unknown initial position and velocity. Near the ends the filter's
transient scales with the parabola's size, so the trial mean of the
acceleration is subtracted first (``remove_mean``; valid when the tool is at
rest at both ends of the record, as in the paper's lead-in/lead-out trials:
the true mean acceleration is then zero).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import integrate, signal

from controllers.ilc.zero_phase import butterworth_sos, zero_phase_lowpass


def double_integrate(acc: np.ndarray, fs: float, *, remove_mean: bool) -> np.ndarray:
    """Position from acceleration by two trapezoidal integrations from zero.

    Parameters
    ----------
    acc : numpy.ndarray
        Acceleration, shape (n,) or (n, n_axes), m/s^2.
    fs : float
        Sample rate, Hz.
    remove_mean : bool
        Subtract the record mean of ``acc`` first (tool at rest at both ends).

    Returns
    -------
    numpy.ndarray
        Position, m, same shape, zero initial position and velocity.
    """
    a = np.asarray(acc, dtype=float)
    if remove_mean:
        a = a - a.mean(axis=0)
    v = integrate.cumulative_trapezoid(a, dx=1.0 / fs, axis=0, initial=0.0)
    return integrate.cumulative_trapezoid(v, dx=1.0 / fs, axis=0, initial=0.0)


@dataclass(frozen=True)
class ComplementaryEstimate:
    """Result of eq. (23).

    Attributes
    ----------
    position : numpy.ndarray
        Fused tool position estimate z_hat, m.
    low : numpy.ndarray
        ``G z_kin``, m.
    high : numpy.ndarray
        ``(1 - G) z_acc``, m.
    z_acc : numpy.ndarray
        Doubly integrated acceleration, m.
    """

    position: np.ndarray
    low: np.ndarray
    high: np.ndarray
    z_acc: np.ndarray


def complementary_fuse(z_low: np.ndarray, z_high: np.ndarray, fs: float, *, cutoff_hz, order: int):
    """``G z_low + (1 - G) z_high`` with ``G`` the zero-phase Butterworth.

    Parameters
    ----------
    z_low, z_high : numpy.ndarray
        Two estimates of the same signal, shape (n,) or (n, n_axes), m.
    fs : float
        Sample rate, Hz.
    cutoff_hz : float or sequence of float
        Cutoff of one pass of G, Hz; one per axis allowed (eq. 24: 4.5, 2.625).
    order : int
        Order of one pass (2 in the paper).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The low and high parts; their sum is the estimate.
    """
    zl = np.asarray(z_low, dtype=float)
    zh = np.asarray(z_high, dtype=float)
    if zl.shape != zh.shape:
        raise ValueError(f"z_kin and z_acc must have the same shape, got {zl.shape} and {zh.shape}")
    cut = np.atleast_1d(np.asarray(cutoff_hz, dtype=float))
    if zl.ndim == 1:
        if cut.size != 1:
            raise ValueError(f"one cutoff expected for a 1-D signal, got {cut.size}")
        return zero_phase_lowpass(zl, fs, cut[0], order), zh - zero_phase_lowpass(zh, fs, cut[0], order)
    if cut.size == 1:
        cut = np.repeat(cut, zl.shape[1])
    if cut.size != zl.shape[1]:
        raise ValueError(f"need one cutoff per axis: {zl.shape[1]} axes, {cut.size} cutoffs")
    low = np.column_stack([zero_phase_lowpass(zl[:, j], fs, cut[j], order) for j in range(zl.shape[1])])
    high = np.column_stack([zh[:, j] - zero_phase_lowpass(zh[:, j], fs, cut[j], order)
                            for j in range(zl.shape[1])])
    return low, high


def complementary_filter(z_kin: np.ndarray, acc: np.ndarray, fs: float, *, cutoff_hz, order: int,
                         remove_mean: bool) -> ComplementaryEstimate:
    """Tool-position estimate of seed 001, eq. (23).

    Parameters
    ----------
    z_kin : numpy.ndarray
        Tool position from motor angles via forward kinematics, shape (n,)
        or (n, n_axes), m.
    acc : numpy.ndarray
        Tool acceleration (accelerometer specific force with gravity removed,
        see :mod:`controllers.estimators.accelerometer`), same shape, m/s^2.
    fs : float
        Sample rate, Hz (250 Hz on the IRC5).
    cutoff_hz : float or sequence of float
        Cutoff of G per axis, Hz (4.5 in x, 2.625 in y).
    order : int
        Butterworth order of one pass (2).
    remove_mean : bool
        Subtract the record mean of ``acc`` before integrating.

    Returns
    -------
    ComplementaryEstimate

    Notes
    -----
    :math:`\\hat z = G(q)\\hat z_{kin} + (1 - G(q))\\hat z_{acc}`, eq. (23).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(1000) / 250.0
    >>> z = 1e-3 * np.sin(2 * np.pi * 3 * t)
    >>> acc = -(2 * np.pi * 3) ** 2 * z
    >>> est = complementary_filter(z, acc, 250.0, cutoff_hz=4.5, order=2, remove_mean=True)
    >>> bool(np.max(np.abs(est.position - z)[250:-250]) < 2e-5)
    True
    """
    z_acc = double_integrate(acc, fs, remove_mean=remove_mean)
    low, high = complementary_fuse(z_kin, z_acc, fs, cutoff_hz=cutoff_hz, order=order)
    return ComplementaryEstimate(position=low + high, low=low, high=high, z_acc=z_acc)


def complementary_response(freq_hz: np.ndarray, fs: float, *, cutoff_hz: float, order: int):
    """Frequency responses of the zero-phase pair: ``(|G|^2, 1 - |G|^2)``.

    Parameters
    ----------
    freq_hz : numpy.ndarray
        Frequencies, Hz.
    fs : float
        Sample rate, Hz.
    cutoff_hz : float
        Cutoff of one pass, Hz.
    order : int
        Order of one pass.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Real, zero-phase low-pass and high-pass responses; they sum to one.
    """
    sos = butterworth_sos(fs, cutoff_hz, order)
    _, h = signal.sosfreqz(sos, worN=np.asarray(freq_hz, dtype=float), fs=fs)
    g = np.abs(h) ** 2
    return g, 1.0 - g
