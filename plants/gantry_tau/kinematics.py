"""Rigid kinematics of the planar Gantry-Tau mechanism (seed 001, section 2.1).

The pymunk model (:mod:`plants.gantry_tau.mechanism`) is the xy-plane
reduction of the 3-DOF Gantry-Tau: two carts run along x on parallel tracks at
``y = +track_y`` (cart 1) and ``y = -track_y`` (cart 2). Cart 1 carries a
parallelogram of two links (keeps the plate orientation constant, the role of
the Tau link clusters), cart 2 one link; all links have length ``L`` and point
in +x from their cart. Plate anchors sit at ``(0, +e)`` (cluster 1) and
``(0, -e)`` (cluster 2) from the plate centre, which is the tool point.

For the rigid mechanism the tool point ``p = (x, y)`` lies on the circle of
radius ``L`` about each *effective centre* ``c_i = (x_ci, cy_i)`` with
``cy_1 = track_y - e`` and ``cy_2 = -(track_y - e)``:

    |p - c_i| = L,  x > x_ci

Motor angle ``q_i`` (rad) and cart position ``x_ci`` (m) are related by the
transmission radius ``rho`` (m/rad, the inverse of the paper's gear ratio
``eta``): ``x_ci = x_home_i + rho * q_i``. The home positions put the motor
zero at the working point ``p = (0, 0)``. This is the "kinematic tool
position" ``z_kin`` of section 6.1: motor angles through the forward
kinematics.

All quantities SI: m, rad, m/s, rad/s.

>>> kin = Kinematics()
>>> q = kin.inverse(0.005, -0.003)
>>> [round(float(v), 9) for v in kin.forward(*q)]
[0.005, -0.003]
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Kinematics"]


@dataclass(frozen=True)
class Kinematics:
    """Forward/inverse kinematics of the rigid planar mechanism.

    Parameters
    ----------
    link_length : float
        Link length L, m (paper: arms of 1.8-2 m).
    track_y : float
        Distance of each track from the x axis, m.
    plate_e : float
        Half distance between the two clusters' anchors on the plate, m.
    rho : float
        Transmission radius, m/rad: cart travel per motor radian (1/eta).

    Notes
    -----
    Seed 001, section 2.1 (mechanism), section 6.1 (``z_kin``). Closed-form
    two-circle intersection; valid while ``|c_2 - c_1| < 2 L``.
    """

    link_length: float = 1.9
    track_y: float = 0.8
    plate_e: float = 0.05
    rho: float = 0.01

    def __post_init__(self):
        for name in ("link_length", "track_y", "rho"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"Kinematics.{name} must be a positive length in SI, got {v!r}")
        if not (0 <= self.plate_e < self.track_y):
            raise ValueError(f"Kinematics.plate_e must lie in [0, track_y), got {self.plate_e!r}")
        if self.track_y - self.plate_e >= self.link_length:
            raise ValueError("Kinematics: link_length must exceed track_y - plate_e")

    @property
    def cy(self) -> tuple[float, float]:
        """y of the effective circle centres of cart 1 and cart 2, m."""
        d = self.track_y - self.plate_e
        return d, -d

    @property
    def x_home(self) -> tuple[float, float]:
        """Cart x positions with the tool at the working point (0, 0), m."""
        c1, c2 = self.cy
        ll = self.link_length
        return -float(np.sqrt(ll * ll - c1 * c1)), -float(np.sqrt(ll * ll - c2 * c2))

    def carts_from_tool(self, x, y):
        """Cart positions for a tool position (rigid inverse kinematics).

        Parameters
        ----------
        x, y : float or numpy.ndarray
            Tool position relative to the working point, m.

        Returns
        -------
        tuple of numpy.ndarray
            Cart x positions ``(x_c1, x_c2)``, m.
        """
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        ll2 = self.link_length ** 2
        c1, c2 = self.cy
        return x - np.sqrt(ll2 - (y - c1) ** 2), x - np.sqrt(ll2 - (y - c2) ** 2)

    def inverse(self, x, y):
        """Motor angles for a tool position.

        Parameters
        ----------
        x, y : float or numpy.ndarray
            Tool position relative to the working point, m.

        Returns
        -------
        tuple of numpy.ndarray
            Motor angles ``(q1, q2)``, rad.
        """
        xc1, xc2 = self.carts_from_tool(x, y)
        h1, h2 = self.x_home
        return (xc1 - h1) / self.rho, (xc2 - h2) / self.rho

    def forward(self, q1, q2):
        """Tool position for motor angles (rigid forward kinematics).

        Parameters
        ----------
        q1, q2 : float or numpy.ndarray
            Motor angles, rad.

        Returns
        -------
        tuple of numpy.ndarray
            Tool position ``(x, y)`` relative to the working point, m.
        """
        h1, h2 = self.x_home
        x1 = h1 + self.rho * np.asarray(q1, float)
        x2 = h2 + self.rho * np.asarray(q2, float)
        c1, c2 = self.cy
        dx, dy = x2 - x1, c2 - c1
        d2 = dx * dx + dy * dy
        half = np.sqrt(self.link_length ** 2 / d2 - 0.25)   # h / d
        # perpendicular (-dy, dx) has +x since dy < 0: the solution ahead of the carts
        x = 0.5 * (x1 + x2) - half * dy
        y = 0.5 * (c1 + c2) + half * dx
        return x, y

    def motor_rates(self, x, y, vx, vy):
        """Motor angular velocities for a tool velocity (rigid Jacobian).

        Parameters
        ----------
        x, y : float or numpy.ndarray
            Tool position, m.
        vx, vy : float or numpy.ndarray
            Tool velocity, m/s.

        Returns
        -------
        tuple of numpy.ndarray
            ``(qd1, qd2)``, rad/s.
        """
        ll2 = self.link_length ** 2
        out = []
        for c in self.cy:
            s = np.sqrt(ll2 - (np.asarray(y, float) - c) ** 2)
            out.append((np.asarray(vx, float) + (np.asarray(y, float) - c) / s
                        * np.asarray(vy, float)) / self.rho)
        return out[0], out[1]
