"""A seeded 30-second choreography for the 37 joints: the animator's command.

Seed 000, section V-A, replays "the first 30 seconds of a 4 min 15 sec long
animation created and fine tuned by a professional animator" as the manually
tuned command. That animation is not available, so this module composes a
plausible one at human speed from three ingredients, per joint:

* minimum-jerk moves between random keyframes placed on a shared "beat"
  timeline (0.5-2 s apart), so the body moves together as an animated figure
  does;
* a few fast gestures: short out-and-back minimum-jerk moves (0.3-0.5 s) on
  the arms, wrists and head, and quick open/close syllables on the mouth;
* a smooth oscillation (0.2-1.2 Hz, a few % of the range: breathing, sway)
  faded in and out.

Every move's duration is at least what the joint's rated speed allows
(``rate_max`` of the joint table times ``speed_fraction``), the motion starts
and ends at the rest pose with zero velocity (one second of hold at each end,
the lead-in/lead-out an ILC run needs), and the result is mapped affinely
into the joint range minus a margin. The commands are sampled at 120 Hz, the
rate of the higher-level controller of section III-B.

Units: time in s, rotary joints in rad, the two linear shoulder joints in m.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Choreography:
    """A sampled joint-command animation.

    Attributes
    ----------
    time : numpy.ndarray
        Sample times, s, shape (n_samples,), ``k / rate``.
    command : numpy.ndarray
        Joint position commands, rad (m for linear joints), shape
        (n_samples, n_joints).
    names : tuple of str
        Joint names, one per column of ``command``.
    rate : float
        Sample rate, Hz.
    seed : int
        The seed the animation was drawn from.
    """

    time: np.ndarray
    command: np.ndarray
    names: tuple[str, ...]
    rate: float
    seed: int

    def column(self, name: str) -> np.ndarray:
        """Command of one joint by name, rad or m."""
        try:
            return self.command[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no joint named {name!r}; joints: {', '.join(self.names)}") from None


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Normalised minimum-jerk profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5.

    Parameters
    ----------
    tau : numpy.ndarray
        Normalised time, 1 (clipped to [0, 1]).

    Returns
    -------
    numpy.ndarray
        Normalised position, 1: 0 at tau <= 0, 1 at tau >= 1, zero velocity
        and acceleration at both ends.

    Notes
    -----
    Peak normalised velocity is 15/8 at tau = 1/2 (Flash & Hogan 1985), so a
    move of amplitude A in D seconds peaks at 1.875 A / D.

    >>> minimum_jerk(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])).tolist()
    [0.0, 0.0, 0.5, 1.0, 1.0]
    """
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10.0 + t * (-15.0 + 6.0 * t))


_PEAK_SPEED = 1.875  # peak of d/dtau of the minimum-jerk profile


def _beats(rng: np.random.Generator, t0: float, t1: float) -> np.ndarray:
    """Shared keyframe times in [t0, t1], s, 0.5-2 s apart (animation beats)."""
    times = [t0]
    while times[-1] < t1:
        times.append(times[-1] + rng.uniform(0.5, 2.0))
    times[-1] = t1
    return np.asarray(times)


def _add_move(q: np.ndarray, t: np.ndarray, start: float, duration: float,
              delta: float) -> None:
    """Add a minimum-jerk step of ``delta`` starting at ``start`` lasting ``duration``."""
    q += delta * minimum_jerk((t - start) / duration)


# Joints that make quick gestures (pointing, head turns); the trunk does not.
_GESTURE_GROUPS = {"arm", "head"}


def choreograph(names: Sequence[str], groups: Sequence[str], lower: Sequence[float],
                upper: Sequence[float], rest: Sequence[float], rate_max: Sequence[float],
                *, duration: float = 30.0, rate: float = 120.0, seed: int = 0,
                margin: float = 0.1, speed_fraction: float = 0.5,
                hold: float = 1.0) -> Choreography:
    """Compose a seeded animation for a set of joints.

    Parameters
    ----------
    names : sequence of str
        Joint names.
    groups : sequence of str
        Joint group per joint (``lower_body``, ``upper_body``, ``shoulder``,
        ``arm``, ``finger``, ``head``, ``mouth``); selects the kind of motion.
    lower, upper : sequence of float
        Joint range, rad (m for linear joints).
    rest : sequence of float
        Rest pose at the start and end, rad or m, inside the range.
    rate_max : sequence of float
        Rated joint speed, rad/s (m/s for linear joints).
    duration : float
        Length of the animation, s.
    rate : float
        Command sample rate, Hz (120 Hz in seed 000, section III-B).
    seed : int
        Seed of the random keyframes; the same seed gives the same animation.
    margin : float
        Fraction of the range kept free at each end, 1.
    speed_fraction : float
        Fraction of ``rate_max`` a move may reach at its peak, 1.
    hold : float
        Rest at the start and end of the animation, s.

    Returns
    -------
    Choreography
        Commands sampled at ``k / rate`` for ``k = 0 .. duration*rate``.

    Examples
    --------
    >>> c = choreograph(["elbow"], ["arm"], [0.0], [2.0], [0.3], [3.0], seed=1)
    >>> c.command.shape
    (3601, 1)
    >>> bool(0.2 <= c.command.min() and c.command.max() <= 1.8)
    True
    """
    n_j = len(names)
    cols = [np.asarray(v, float) for v in (lower, upper, rest, rate_max)]
    if any(len(c) != n_j for c in cols) or len(groups) != n_j:
        raise ValueError("names, groups, lower, upper, rest and rate_max must have one "
                         f"entry per joint ({n_j})")
    lo, hi, q_rest, v_max = cols
    if np.any(hi <= lo) or np.any(q_rest < lo) or np.any(q_rest > hi) or np.any(v_max <= 0):
        raise ValueError("each joint needs lower < upper, rest inside the range and "
                         "rate_max > 0")
    if not 0.0 <= margin < 0.5:
        raise ValueError(f"margin must be in [0, 0.5), got {margin}")
    outside = [nm for nm, a, b, r in zip(names, lo, hi, q_rest)
               if not a + margin * (b - a) <= r <= b - margin * (b - a)]
    if outside:
        raise ValueError(f"rest pose inside the range minus the {margin:.0%} margin needed "
                         f"for: {', '.join(outside)}")

    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    # One beat timeline for the whole figure; joints then pick their own beats.
    beats = _beats(rng, hold, duration - hold)
    q = np.empty((n, n_j))
    hands: dict[str, np.ndarray] = {}
    for j in range(n_j):
        jr = np.random.default_rng([seed, j])
        span = hi[j] - lo[j]
        band_lo, band_hi = lo[j] + margin * span, hi[j] - margin * span
        speed = speed_fraction * v_max[j]
        qj = np.full(n, q_rest[j])
        if groups[j] == "finger":
            # Fingers of a hand close and open together (grasp, point), each
            # with its own lag and depth; the hand pattern is drawn once per side.
            side = names[j].split("_")[0]
            if side not in hands:
                hands[side] = _finger_pattern(np.random.default_rng([seed, 1000 + len(hands)]),
                                              t, beats)
            lag = jr.uniform(0.0, 0.08)
            depth = jr.uniform(0.6, 1.0)
            qj = q_rest[j] + depth * (band_hi - q_rest[j]) * np.interp(t - lag, t, hands[side])
        elif groups[j] == "mouth":
            qj = _speech(jr, t, q_rest[j], band_lo, band_hi, speed, hold, duration)
        else:
            level = q_rest[j]
            # Keyframes on a random subset of beats, the last beat returns to rest.
            for b0, b1 in zip(beats[:-1], beats[1:]):
                last = b1 >= beats[-1]
                if not last and jr.random() < 0.35:
                    continue
                target = q_rest[j] if last else jr.uniform(band_lo, band_hi)
                delta = target - level
                move = max(b1 - b0, _PEAK_SPEED * abs(delta) / speed, 0.25)
                start = b1 - move if last else b0
                if not last and start + move > beats[-1] - 0.5:
                    continue  # would still be moving when the figure returns to rest
                _add_move(qj, t, start, move, delta)
                level = target
            if groups[j] in _GESTURE_GROUPS:
                for _ in range(jr.integers(1, 4)):
                    d = jr.uniform(0.3, 0.5)
                    amp = jr.uniform(0.05, 0.15) * span * jr.choice([-1.0, 1.0])
                    amp = np.sign(amp) * min(abs(amp), speed * d / 2 / _PEAK_SPEED)
                    t0 = jr.uniform(hold + 1.0, duration - hold - 1.0 - 2 * d)
                    _add_move(qj, t, t0, d, amp)
                    _add_move(qj, t, t0 + d, d, -amp)
            # A slow sway, faded in and out so the ends stay at rest.
            f = jr.uniform(0.2, 1.2)
            amp = min(jr.uniform(0.01, 0.04) * span, speed / (2 * np.pi * f) / 4)
            fade = minimum_jerk((t - hold) / 2.0) * minimum_jerk((duration - hold - t) / 2.0)
            qj += amp * fade * np.sin(2 * np.pi * f * (t - hold) + jr.uniform(0, 2 * np.pi))
        # Keep the margin: shrink the deviation from rest where it overshoots.
        dev = qj - q_rest[j]
        up, down = dev.max(), -dev.min()
        room_up, room_down = band_hi - q_rest[j], q_rest[j] - band_lo
        scale = min(1.0, room_up / up if up > room_up else 1.0,
                    room_down / down if down > room_down else 1.0)
        q[:, j] = q_rest[j] + scale * dev
    return Choreography(time=t, command=q, names=tuple(names), rate=float(rate), seed=seed)


def _finger_pattern(rng: np.random.Generator, t: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """Hand closure 0 (open, rest) .. 1 (closed) on the beats, normalised."""
    c = np.zeros_like(t)
    level = 0.0
    for b0, b1 in zip(beats[:-1], beats[1:]):
        last = b1 >= beats[-1]
        if not last and rng.random() < 0.5:
            continue
        target = 0.0 if last else rng.uniform(0.0, 1.0)
        move = min(b1 - b0, 0.6)
        # The last move ends 0.1 s early: room for each finger's lag (< 0.08 s).
        start = b1 - 0.1 - move if last else b0
        _add_move(c, t, start, move, target - level)
        level = target
    return c


def _speech(rng: np.random.Generator, t: np.ndarray, q_rest: float, band_lo: float,
            band_hi: float, speed: float, hold: float, duration: float) -> np.ndarray:
    """Mouth: phrases of syllables (open-close, 0.5-1 s each: slow, stressed speech) with pauses."""
    q = np.full_like(t, q_rest)
    now = hold + rng.uniform(0.0, 1.0)
    end = duration - hold - 0.5
    while now < end:
        phrase_end = min(end, now + rng.uniform(1.5, 4.0))
        while now < phrase_end:
            d = rng.uniform(0.5, 1.0)
            open_to = rng.uniform(0.3, 1.0) * (band_hi - q_rest) + q_rest
            amp = min(open_to - q_rest, speed * (d / 2) / _PEAK_SPEED)
            _add_move(q, t, now, d / 2, amp)
            _add_move(q, t, now + d / 2, d / 2, -amp)
            now += d
        now += rng.uniform(0.5, 2.0)
    return q
