"""Choreographed reference and model-inversion start (seed 000, sections IV-B, V-A)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from controllers.identification.sopdt import SopdtFit
from controllers.ilc.zero_phase import zero_phase_lowpass


@dataclass(frozen=True)
class Choreography:
    """Smoothed choreographed motion.

    Attributes
    ----------
    pos : numpy.ndarray
        Position, rad, shape like the measured input.
    vel : numpy.ndarray
        Velocity, rad/s.
    acc : numpy.ndarray
        Acceleration, rad/s^2.
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


def _difference(x: np.ndarray, fs: float, kind: str) -> np.ndarray:
    if kind == "forward":
        d = np.empty_like(x)
        d[:-1] = (x[1:] - x[:-1]) * fs
        d[-1] = d[-2]
        return d
    if kind == "central":
        return np.gradient(x, 1.0 / fs, axis=0)
    raise ValueError(f"difference must be 'forward' (the paper's) or 'central', got {kind!r}")


def choreographed_reference(theta_measured: np.ndarray, fs: float, *, cutoff_hz: float, order: int,
                            difference: str) -> Choreography:
    """Position, velocity and acceleration of the intended motion from a measured one.

    Parameters
    ----------
    theta_measured : numpy.ndarray
        Joint positions measured while playing the manual command, shape
        (n,) or (n, n_joints), rad.
    fs : float
        Sample rate, Hz.
    cutoff_hz : float
        Butterworth cutoff, Hz (2 Hz in the paper).
    order : int
        Order of one pass (the paper does not say; 2 is MATLAB's usual choice).
    difference : str
        "forward" (the paper: raw position differentiated by forward
        differences, which leads by half a sample per derivative) or
        "central" (no lead).

    Returns
    -------
    Choreography
        Zero-phase filtered position, velocity and acceleration.

    Notes
    -----
    Seed 000, section V-A: "lowpass Butterworth filter of a cutoff frequency
    of 2 Hz for forward and reverse passes ... differentiate the raw position
    once to get the velocity and twice to get the acceleration using forward
    difference and apply the same zero phase filtering".

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 10, 1 / 120)
    >>> ch = choreographed_reference(np.sin(t), 120.0, cutoff_hz=2.0, order=2, difference="central")
    >>> bool(np.allclose(ch.vel[240:-240], np.cos(t[240:-240]), atol=1e-3))
    True
    """
    th = np.asarray(theta_measured, dtype=float)
    v_raw = _difference(th, fs, difference)
    a_raw = _difference(v_raw, fs, difference)
    f = lambda x: zero_phase_lowpass(x, fs, cutoff_hz, order)  # noqa: E731
    return Choreography(pos=f(th), vel=f(v_raw), acc=f(a_raw))


def invert_sopdt(fit: SopdtFit | Sequence[SopdtFit], pos: np.ndarray, vel: np.ndarray,
                 acc: np.ndarray, fs: float, *, extra_advance_s: float) -> np.ndarray:
    """Model-inversion command of seed 000: eq. (2) solved for theta_c.

    Parameters
    ----------
    fit : SopdtFit or sequence of SopdtFit
        Joint model(s); one per column when ``pos`` is 2-D.
    pos : numpy.ndarray
        Desired position, shape (n,) or (n, n_joints), rad.
    vel : numpy.ndarray
        Desired velocity, rad/s, same shape.
    acc : numpy.ndarray
        Desired acceleration, rad/s^2, same shape.
    fs : float
        Sample rate of the command, Hz.
    extra_advance_s : float
        Advance added to the model delay T, s. The command is zero-order
        held, which delays it by half a sample on average: ``0.5/fs``
        compensates that; 0 applies the paper's formula literally.

    Returns
    -------
    numpy.ndarray
        ``theta_c(t) = a2*acc(t+T') + a1*vel(t+T') + a0*pos(t+T') + c`` with
        ``T' = T + extra_advance_s``, rad, same shape as ``pos``. The signal
        is read by linear interpolation; past the end the last value holds.

    Notes
    -----
    Seed 000, eq. (2) with the choreographed position, velocity and
    acceleration inserted (section V-A, second scenario).

    Examples
    --------
    >>> import numpy as np
    >>> from controllers.identification.sopdt import SopdtFit
    >>> m = SopdtFit(a2=0.0, a1=0.0, a0=2.0, T=0.1, offset=0.0, residual_rms=0.0,
    ...              fit_percent=100.0, initial=())
    >>> t = np.arange(5) / 10.0
    >>> invert_sopdt(m, t, np.ones(5), np.zeros(5), 10.0, extra_advance_s=0.0).round(3).tolist()
    [0.2, 0.4, 0.6, 0.8, 0.8]
    """
    p, v, a = (np.asarray(x, dtype=float) for x in (pos, vel, acc))
    if not (p.shape == v.shape == a.shape):
        raise ValueError(f"pos, vel, acc must have the same shape, got {p.shape}, {v.shape}, {a.shape}")
    one_d = p.ndim == 1
    fits = [fit] if isinstance(fit, SopdtFit) else list(fit)
    if one_d:
        p, v, a = p[:, None], v[:, None], a[:, None]
    if len(fits) != p.shape[1]:
        raise ValueError(f"need one SopdtFit per joint: {p.shape[1]} joints, {len(fits)} fits")
    t = np.arange(p.shape[0]) / fs
    out = np.empty_like(p)
    for j, m in enumerate(fits):
        raw = m.a2 * a[:, j] + m.a1 * v[:, j] + m.a0 * p[:, j] + m.offset
        out[:, j] = np.interp(t + m.T + extra_advance_s, t, raw)
    return out[:, 0] if one_d else out
