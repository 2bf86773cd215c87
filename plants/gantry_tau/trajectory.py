"""The square-like test path of seed 001, section 3.1 (SI: m, s, m/s).

A 10 mm square in the xy-plane, run twice; the motion starts at the
upper-left corner, which is the working point (tool at (0, 0), motor angles
zero, so every trial starts at rest on a zero reference), and goes downwards
(-y), then +x, +y, -x: the square spans x in [0, 10] mm, y in [-10, 0] mm,
well inside the gauges' +-15 mm. Every side starts and ends at rest ("sharp edges", v_ref = 0 in the
corners). The velocity along a side is a smooth trapezoid: sin^2 ramps with
peak acceleration ``a_max``, cruise at the programmed speed ``v`` if the
side is long enough. With v = 100 mm/s and a_max = 1.5 m/s^2 a 10 mm side
cannot reach v: the peak is sqrt(2 a_max d / pi) = 97.7 mm/s, "slightly
below v = 100 mm/s" as the paper says.

Choices where the paper is silent (figures missing): a_max = 1.5 m/s^2, a
``dwell`` of 0.1 s at every corner (IRC5 fine point), 0.3 s rest before and
0.5 s after the motion. Lead-in = the rest plus the first two sides,
learning part = the next full round (sides 3-6), lead-out = sides 7-8 plus
the final rest. The ILC weighting (eq. (21)) ramps up over the last ``r``
samples of the lead-in and down over the first ``r`` of the lead-out.

>>> tr = square_path(fs=250.0)
>>> round(float(tr.vx.max() + 0.0), 4), round(float(tr.vy.max()), 4)
(0.0977, 0.0977)
>>> tr.learning.start, tr.learning.stop, tr.n
(227, 532, 810)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import Kinematics

__all__ = ["SquarePath", "square_path", "side_profile"]


def side_profile(d: float, v: float, a_max: float):
    """Smooth rest-to-rest profile along one side.

    Parameters
    ----------
    d : float
        Side length, m.
    v : float
        Programmed speed, m/s.
    a_max : float
        Peak acceleration, m/s^2.

    Returns
    -------
    (callable, float)
        ``f(t) -> (s, v, a)`` for t in [0, T] (arrays, SI) and the duration T, s.

    Examples
    --------
    >>> f, T = side_profile(0.01, 0.1, 1.5)
    >>> round(T, 4), round(float(f(np.array([T]))[0][0]), 6)
    (0.2047, 0.01)
    """
    if d <= 0 or v <= 0 or a_max <= 0:
        raise ValueError(f"side_profile: d, v, a_max must be > 0, got {d}, {v}, {a_max}")
    ta = math.pi * v / (2 * a_max)
    if v * ta > d:                       # no cruise: lower the peak speed
        v = math.sqrt(2 * a_max * d / math.pi)
        ta = math.pi * v / (2 * a_max)
    tc = (d - v * ta) / v
    T = 2 * ta + tc

    def f(t):
        t = np.clip(np.asarray(t, float), 0.0, T)
        s = np.empty_like(t)
        vel = np.empty_like(t)
        acc = np.empty_like(t)
        up = t < ta
        cr = (t >= ta) & (t <= ta + tc)
        dn = t > ta + tc
        w = math.pi / ta
        tu = t[up]
        s[up] = 0.5 * v * (tu - np.sin(w * tu) / w)
        vel[up] = 0.5 * v * (1 - np.cos(w * tu))
        acc[up] = 0.5 * v * w * np.sin(w * tu)
        s[cr] = 0.5 * v * ta + v * (t[cr] - ta)
        vel[cr] = v
        acc[cr] = 0.0
        td = T - t[dn]
        s[dn] = d - 0.5 * v * (td - np.sin(w * td) / w)
        vel[dn] = 0.5 * v * (1 - np.cos(w * td))
        acc[dn] = -0.5 * v * w * np.sin(w * td)
        return s, vel, acc

    return f, T


@dataclass
class SquarePath:
    """Sampled tool reference with its lead-in / learning / lead-out split.

    Attributes
    ----------
    fs : float
        Sample rate, Hz.
    t, x, y, vx, vy, ax, ay : numpy.ndarray
        Time (s), tool position relative to the working point (m), velocity
        (m/s), acceleration (m/s^2).
    learning : slice
        Samples of the learning part (fully learned, where eq. (31) is taken).
    """

    fs: float
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    learning: slice

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def lead_in(self) -> int:
        """Samples before the learning part."""
        return self.learning.start

    @property
    def lead_out(self) -> int:
        """Samples after the learning part."""
        return self.n - self.learning.stop

    def motor_refs(self, kin: Kinematics):
        """Motor-angle and motor-velocity references by the rigid IK.

        Parameters
        ----------
        kin : Kinematics
            Mechanism kinematics.

        Returns
        -------
        tuple of numpy.ndarray
            ``q_ref`` (n, 2) in rad and ``qd_ref`` (n, 2) in rad/s.
        """
        q = np.column_stack(kin.inverse(self.x, self.y))
        qd = np.column_stack(kin.motor_rates(self.x, self.y, self.vx, self.vy))
        return q, qd


def square_path(side: float = 0.010, speed: float = 0.100, a_max: float = 1.5,
                dwell: float = 0.1, rounds: int = 2, rest_before: float = 0.3,
                rest_after: float = 0.5, fs: float = 250.0,
                learn_sides: tuple[int, int] = (2, 6)) -> SquarePath:
    """The square path of section 3.1 sampled at fs.

    Parameters
    ----------
    side : float
        Side length, m (paper: 10 mm).
    speed : float
        Programmed tool speed, m/s (paper: 0.1 for ILC, 0.01 for Fig. 4a).
    a_max : float
        Peak path acceleration, m/s^2.
    dwell : float
        Stop at each corner, s.
    rounds : int
        Number of rounds (paper: 2).
    rest_before, rest_after : float
        Standstill before and after the motion, s.
    fs : float
        Sample rate, Hz.
    learn_sides : tuple of int
        The learning part spans sides ``[a, b)`` (0-based), from the corner
        before side a to the corner after side b-1.

    Returns
    -------
    SquarePath
    """
    if rounds < 1:
        raise ValueError(f"square_path: rounds must be >= 1, got {rounds}")
    n_sides = 4 * rounds
    a, b = learn_sides
    if not 0 <= a < b <= n_sides:
        raise ValueError(f"square_path: learn_sides must satisfy 0 <= a < b <= {n_sides}, "
                         f"got {learn_sides}")
    f, T = side_profile(side, speed, a_max)
    dirs = [(0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
    seg = T + dwell
    total = rest_before + n_sides * seg + rest_after
    n = int(round(total * fs)) + 1
    t = np.arange(n) / fs
    x = np.zeros(n)
    y = np.zeros(n)
    vx, vy, ax, ay = (np.zeros(n) for _ in range(4))
    cx, cy = 0.0, 0.0
    for k in range(n_sides):
        dx, dy = dirs[k % 4]
        t0 = rest_before + k * seg
        m = (t >= t0) & (t < t0 + seg)
        s, v, acc = f(t[m] - t0)
        x[m], y[m] = cx + dx * s, cy + dy * s
        vx[m], vy[m], ax[m], ay[m] = dx * v, dy * v, dx * acc, dy * acc
        cx, cy = cx + dx * side, cy + dy * side
        x[t >= t0 + seg], y[t >= t0 + seg] = cx, cy
    i0 = int(round((rest_before + a * seg) * fs))
    i1 = int(round((rest_before + b * seg) * fs))
    return SquarePath(fs, t, x, y, vx, vy, ax, ay, slice(i0, i1))
