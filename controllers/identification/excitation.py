"""Excitation signals for identification experiments.

White noise around a mid-range offset and a 0-2 Hz chirp for the joint models
of seed 000 (section IV-B), steps for the delay check (seed 000) and the motor
ARX models (seed 001, section 4.1), PRBS for the black-box structure models
(seed 001, section 4.2). Every random signal takes an explicit seed.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import signal


def _check_n_fs(n: int, fs: float) -> None:
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer number of samples >= 2, got {n!r}")
    if not fs > 0:
        raise ValueError(f"fs must be a positive sample rate in Hz, got {fs!r}")


def white_noise(n: int, fs: float, *, amplitude: float, offset: float,
                bandwidth_hz: float | None, seed: int) -> np.ndarray:
    """Gaussian white noise around an offset, optionally band-limited.

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate, Hz.
    amplitude : float
        Standard deviation of the noise, unit of the signal (rad for a joint).
    offset : float
        Mean value (e.g. the middle of the joint range), rad.
    bandwidth_hz : float or None
        If given, the noise is low-passed by a 4th-order Butterworth (causal)
        with this cutoff, Hz, and rescaled to ``amplitude``.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    numpy.ndarray
        Signal, shape (n,).

    Examples
    --------
    >>> x = white_noise(12000, 120.0, amplitude=0.1, offset=0.5, bandwidth_hz=None, seed=1)
    >>> round(float(x.mean()), 2), round(float(x.std()), 2)
    (0.5, 0.1)
    """
    _check_n_fs(n, fs)
    w = np.random.default_rng(seed).standard_normal(int(n))
    if bandwidth_hz is not None:
        if not 0 < bandwidth_hz < fs / 2:
            raise ValueError(f"bandwidth_hz must lie in (0, fs/2) = (0, {fs / 2:g}) Hz, got {bandwidth_hz!r}")
        w = signal.sosfilt(signal.butter(4, bandwidth_hz, fs=fs, output="sos"), w)
        w /= np.std(w)
    return offset + amplitude * w


def chirp(n: int, fs: float, *, f0_hz: float, f1_hz: float, amplitude: float, offset: float) -> np.ndarray:
    """Linear frequency sweep (seed 000 checks its model with 0-2 Hz).

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate, Hz.
    f0_hz, f1_hz : float
        Start and end frequency, Hz.
    amplitude : float
        Sine amplitude, unit of the signal (rad).
    offset : float
        Mean value, rad.

    Returns
    -------
    numpy.ndarray
        ``offset + amplitude*sin(phase(t))``, shape (n,).

    Examples
    --------
    >>> x = chirp(1200, 120.0, f0_hz=0.0, f1_hz=2.0, amplitude=0.2, offset=0.0)
    >>> round(float(x.max()), 2)
    0.2
    """
    _check_n_fs(n, fs)
    t = np.arange(int(n)) / fs
    return offset + amplitude * signal.chirp(t, f0=f0_hz, t1=t[-1], f1=f1_hz, method="linear", phi=-90)


def step(n: int, fs: float, *, t_step: float, amplitude: float, offset: float) -> np.ndarray:
    """A step of ``amplitude`` at ``t_step`` from ``offset``.

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate, Hz.
    t_step : float
        Step time, s (the first sample at or after it takes the new value).
    amplitude : float
        Step height, unit of the signal (rad, m).
    offset : float
        Value before the step.

    Returns
    -------
    numpy.ndarray
        Shape (n,).

    Examples
    --------
    >>> step(5, 10.0, t_step=0.2, amplitude=1.0, offset=0.0).tolist()
    [0.0, 0.0, 1.0, 1.0, 1.0]
    """
    _check_n_fs(n, fs)
    k = np.arange(int(n))
    return np.where(k >= math.ceil(t_step * fs - 1e-9), offset + amplitude, offset).astype(float)


def prbs(n: int, *, amplitude: float, offset: float, samples_per_bit: int, seed: int) -> np.ndarray:
    """Pseudo-random binary sequence (maximum-length) with a clock divider.

    Parameters
    ----------
    n : int
        Number of samples.
    amplitude : float
        Level is ``offset ± amplitude``, unit of the signal (m in seed 001: 1 mm).
    offset : float
        Mean level.
    samples_per_bit : int
        Samples each bit is held; sets the frequency content (most power
        below ``fs / samples_per_bit``).
    seed : int
        Selects the initial register state (non-zero).

    Returns
    -------
    numpy.ndarray
        Shape (n,).

    Examples
    --------
    >>> x = prbs(1000, amplitude=1e-3, offset=0.0, samples_per_bit=3, seed=2)
    >>> sorted(set(x.round(6).tolist()))
    [-0.001, 0.001]
    """
    if int(samples_per_bit) != samples_per_bit or samples_per_bit < 1:
        raise ValueError(f"samples_per_bit must be an integer >= 1, got {samples_per_bit!r}")
    _check_n_fs(n, 1.0)
    n_bits = math.ceil(n / samples_per_bit)
    nbits = max(4, math.ceil(math.log2(n_bits + 1)))
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nbits)
    if not state.any():
        state[0] = 1
    seq, _ = signal.max_len_seq(nbits, state=state, length=n_bits)
    levels = np.repeat(2.0 * seq - 1.0, int(samples_per_bit))[: int(n)]
    return offset + amplitude * levels
