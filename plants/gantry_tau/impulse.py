"""Impulse-response test of seed 001, section 4.2, on the simulated mechanism.

A short force pulse on the tool plate (x or y), the motors braked (the paper
finds no difference between braked and released brakes), the tool position
read by the length gauges; the resonance is the peak of the zero-padded
amplitude spectrum of the gauge signal, refined by parabolic interpolation.

>>> r = impulse_test("y", duration=2.0)
>>> abs(r.frequency - 11.5) < 0.6
True
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import GantryParams
from .unit import GantryTauUnit

__all__ = ["ImpulseResult", "impulse_test", "peak_frequency"]


@dataclass
class ImpulseResult:
    """Gauge response to a force pulse.

    Attributes
    ----------
    t : numpy.ndarray
        Time, s.
    x, y : numpy.ndarray
        Gauge readings minus the initial value, m.
    frequency : float
        Dominant frequency of the response in the pulse direction, Hz.
    cross_frequency : float
        Dominant frequency in the other direction, Hz (nan if no motion).
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    frequency: float
    cross_frequency: float


def peak_frequency(sig: np.ndarray, fs: float, fmin: float = 1.0, fmax: float = 100.0,
                   pad: int = 16) -> float:
    """Frequency of the largest spectral peak of a signal.

    Parameters
    ----------
    sig : numpy.ndarray
        Signal, any unit.
    fs : float
        Sample rate, Hz.
    fmin, fmax : float
        Search band, Hz.
    pad : int
        Zero-padding factor of the FFT.

    Returns
    -------
    float
        Peak frequency, Hz (parabolic interpolation of the log magnitude).

    Examples
    --------
    >>> t = np.arange(4000) / 1000.0
    >>> round(peak_frequency(np.exp(-t) * np.sin(2 * np.pi * 7.4 * t), 1000.0), 2)
    7.4
    """
    s = np.asarray(sig, float) - np.mean(sig)
    nfft = pad * len(s)
    spec = np.abs(np.fft.rfft(s * np.hanning(len(s)), nfft))
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    band = np.flatnonzero((f >= fmin) & (f <= fmax))
    if spec[band].max() == 0:
        return float("nan")
    k = band[np.argmax(spec[band])]
    a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
    delta = 0.5 * (a - c) / (a - 2 * b + c)
    return float(f[k] + delta * (f[1] - f[0]))


def impulse_test(direction: str, params: GantryParams | None = None, braked: bool = True,
                 force: float = 200.0, width: float = 0.005, duration: float = 4.0,
                 seed: int = 0) -> ImpulseResult:
    """Hit the tool plate and record the gauges at 1 kHz.

    Parameters
    ----------
    direction : str
        ``"x"`` or ``"y"``.
    params : GantryParams, optional
        Mechanism parameters (defaults if None).
    braked : bool
        Motors braked (carts locked to the frame).
    force : float
        Pulse amplitude, N.
    width : float
        Pulse duration, s.
    duration : float
        Record length, s.
    seed : int
        Sensor noise seed.

    Returns
    -------
    ImpulseResult
    """
    if direction not in ("x", "y"):
        raise ValueError(f"direction must be 'x' or 'y', got {direction!r}")
    p = params or GantryParams()
    unit = GantryTauUnit("impulse")
    pars = {f: getattr(p, f) for f in p.__dataclass_fields__}
    pars["braked"] = 1.0 if braked else 0.0
    unit.setup(pars, seed)
    sig = np.zeros(6)
    unit.bind(sig, {"f_ext_x": 0, "f_ext_y": 1}, {"gauge_x": 2, "gauge_y": 3})
    h = 1e-3
    n = int(round(duration / h))
    n_pulse = int(round(width / h))
    out = np.empty((n, 2))
    k_dir = 0 if direction == "x" else 1
    for k in range(n):
        sig[0] = sig[1] = 0.0
        if k < n_pulse:
            sig[k_dir] = force
        unit.exchange(k * h)
        out[k] = sig[2:4]
        unit.do_step(k * h, h)
    out -= out[0]
    t = np.arange(n) * h
    main, cross = out[:, k_dir], out[:, 1 - k_dir]
    f_main = peak_frequency(main, 1.0 / h)
    f_cross = peak_frequency(cross, 1.0 / h) if np.ptp(cross) > 1e-6 else float("nan")
    return ImpulseResult(t, out[:, 0], out[:, 1], f_main, f_cross)
