"""Accelerometer model of seed 001, eq. (1): ``y_a = a_s - g_s + delta + e``.

An accelerometer measures specific force: the linear acceleration of the
sensor minus gravity, both in the sensor frame. Seed 001 measures the tool
in the xy-plane, which is horizontal ("motion in xy-direction (horizontal
motion)", section 2.3), so gravity is along -z and has no x or y component
for an ideal mounting. A small mounting tilt (the paper: orientation "hard
to determine with a good accuracy") leaks ``g*sin(tilt)`` into x/y as a
constant, which belongs to the slowly varying offset ``delta``.
"""
from __future__ import annotations

import numpy as np


def _rotation(rotation, dim):
    R = np.eye(dim) if rotation is None else np.asarray(rotation, dtype=float)
    if R.shape != (dim, dim):
        raise ValueError(f"rotation must be a ({dim}, {dim}) sensor-to-world matrix, got shape {R.shape}")
    if not np.allclose(R.T @ R, np.eye(dim), atol=1e-9):
        raise ValueError("rotation must be orthonormal (a rotation matrix)")
    return R


def specific_force(acc_world: np.ndarray, *, gravity: np.ndarray, rotation: np.ndarray | None) -> np.ndarray:
    """Ideal accelerometer output: ``R^T (a - g)`` (eq. (1) without offset and noise).

    Parameters
    ----------
    acc_world : numpy.ndarray
        Sensor acceleration in the world (robot base) frame, shape (n, d), m/s^2.
    gravity : numpy.ndarray
        Gravity vector in the world frame, shape (d,), m/s^2 (e.g. (0, 0, -9.81)
        with z up; (0, 0) for the horizontal xy-plane of seed 001).
    rotation : numpy.ndarray or None
        Sensor-to-world rotation matrix, (d, d); None: aligned.

    Returns
    -------
    numpy.ndarray
        Specific force in the sensor frame, shape (n, d), m/s^2.

    Examples
    --------
    >>> import numpy as np
    >>> specific_force(np.zeros((1, 3)), gravity=np.array([0, 0, -9.81]), rotation=None).tolist()
    [[0.0, 0.0, 9.81]]
    """
    a = np.atleast_2d(np.asarray(acc_world, dtype=float))
    g = np.asarray(gravity, dtype=float)
    R = _rotation(rotation, a.shape[1])
    if g.shape != (a.shape[1],):
        raise ValueError(f"gravity must have shape ({a.shape[1]},), got {g.shape}")
    return (a - g) @ R  # row-wise R^T (a - g)


def acceleration_from_specific_force(f_sensor: np.ndarray, *, gravity: np.ndarray,
                                     rotation: np.ndarray | None) -> np.ndarray:
    """Invert :func:`specific_force`: ``a = R f + g``.

    Parameters
    ----------
    f_sensor : numpy.ndarray
        Calibrated accelerometer output, shape (n, d), m/s^2.
    gravity : numpy.ndarray
        Gravity in the world frame, shape (d,), m/s^2.
    rotation : numpy.ndarray or None
        Sensor-to-world rotation, (d, d); None: aligned.

    Returns
    -------
    numpy.ndarray
        Acceleration in the world frame, shape (n, d), m/s^2.
    """
    f = np.atleast_2d(np.asarray(f_sensor, dtype=float))
    R = _rotation(rotation, f.shape[1])
    return f @ R.T + np.asarray(gravity, dtype=float)
