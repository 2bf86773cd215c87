"""Zero-phase (forward-backward) Butterworth low-pass filtering.

Used between trials, off line, where the whole record is available: the error
filter of the P-type update (seed 000, section IV-A, "filtfilt.m"), the 2 Hz
smoothing of the choreographed motion (seed 000, section V-A) and the
complementary filter of seed 001, eq. (23).
"""
from __future__ import annotations

import numpy as np
from scipy import signal


def butterworth_sos(fs: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Digital Butterworth low-pass in second-order sections.

    Parameters
    ----------
    fs : float
        Sample rate of the signal, Hz.
    cutoff_hz : float
        -3 dB cutoff of one pass, Hz; must lie in (0, fs/2).
    order : int
        Filter order (of one pass), >= 1.

    Returns
    -------
    numpy.ndarray
        Second-order sections, shape (n_sections, 6).
    """
    if not np.isfinite(fs) or fs <= 0:
        raise ValueError(f"fs must be a positive sample rate in Hz, got {fs!r}")
    if not (0.0 < cutoff_hz < fs / 2):
        raise ValueError(f"cutoff_hz must lie in (0, fs/2) = (0, {fs / 2:g}) Hz, got {cutoff_hz!r}")
    if int(order) != order or order < 1:
        raise ValueError(f"order must be an integer >= 1, got {order!r}")
    return signal.butter(int(order), cutoff_hz, btype="low", fs=fs, output="sos")


def zero_phase_lowpass(x: np.ndarray, fs: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Filter forward and backward with a Butterworth low-pass (like MATLAB ``filtfilt``).

    Parameters
    ----------
    x : numpy.ndarray
        Signal, any unit; shape (n_samples,) or (n_samples, n_channels), time
        along axis 0.
    fs : float
        Sample rate, Hz.
    cutoff_hz : float
        Cutoff of one pass, Hz (the two passes give -6 dB there).
    order : int
        Order of one pass (the magnitude response is that of one pass squared).

    Returns
    -------
    numpy.ndarray
        Filtered signal, same shape and unit as ``x``, no phase shift.

    Notes
    -----
    The zero-phase response is :math:`|G(e^{i\\omega})|^2`. Ends are handled by
    odd extension (scipy's default, close to MATLAB's ``filtfilt``).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 4, 1 / 120)
    >>> y = zero_phase_lowpass(np.sin(2 * np.pi * 0.5 * t), 120.0, 2.0, 2)
    >>> round(float(np.max(y[120:-120])), 3), round(1 / (1 + (0.5 / 2.0) ** 4), 3)
    (0.996, 0.996)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[0] < 2:
        raise ValueError(f"need at least 2 samples along axis 0 to filter, got shape {x.shape}")
    sos = butterworth_sos(fs, cutoff_hz, order)
    padlen = min(3 * (2 * sos.shape[0] + 1), x.shape[0] - 1)
    return signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)
