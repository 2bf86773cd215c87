"""How the joint table ``joints.csv`` is derived: body segments and actuators.

Seed 000 (section III-A) gives the joint list, the 600 psi supply and the
sensors, nothing else. The numbers below are the choices of a plausible
human-size animatronic figure (about 1.75 m, 60 kg moving above the base,
aluminium frame, skin), written as a few physical quantities per joint from
which every FMU parameter follows by the rules of :func:`derive`:

* moved mass and the distance of its centre of mass from the axis give the
  gravity torque ``tau_g = m g l`` and, with the radius of gyration about the
  centre of mass, the inertia ``J = m (l^2 + k^2)``;
* the cylinder bore/rod and the moment arm ``r`` give the piston areas and the
  stall torque ``p_s A_a r``; every joint is sized so that gravity takes at
  most about a third of its stall torque;
* the rated speed gives the valve rated flow ``Q_rated`` (full opening, no load,
  half the supply pressure across each metering edge);
* the nominal position-loop gain ``K_v`` (1/s; the joint behaves as a
  velocity source ``rate_max * valve_cmd``, so the loop crossover is
  ``K_theta * rate_max``) gives ``K_theta = K_v / rate_max``: about 2 Hz for the
  trunk, 3-5 Hz for arms and head, well below each joint's hydraulic
  resonance.

Run ``python -m plants.humanoid.sizing`` to rewrite ``joints.csv``; a test
checks the file agrees with this module. Units SI: rad (m for the linear
shoulder joints), kg, N·m (N), m, m^2, m^3, m^3/s.
"""
from __future__ import annotations

import csv
import io
import math
import sys
from dataclasses import dataclass
from pathlib import Path

from plants.hydraulic_joint.substep import stable_substep

G = 9.81            # gravitational acceleration, m/s^2
P_SUPPLY = 4.137e6  # 600 psi supply of seed 000 sec. III-A, Pa
# HydraulicJoint defaults this table leaves alone (plants/hydraulic_joint/README.md);
# they enter the rated speed and the choice of the integration substep.
DP_RATED = 3.45e6   # valve rating drop per metering edge (1000 psi), Pa
STEP = 1e-3         # communication step of the 1 kHz lower level (sec. III-B), s
PI = math.pi


@dataclass(frozen=True)
class Spec:
    """Physical description of one joint (inputs of :func:`derive`).

    Attributes
    ----------
    name, group : str
        Joint name and group (see :data:`plants.humanoid.robot.GROUP_SIZES`).
    lower, upper, rest : float
        Range and rest pose, rad (m if linear).
    mass : float
        Mass moved by the joint, kg.
    com : float
        Distance of its centre of mass from the axis, m (0 for a joint about
        the vertical, where gravity does not act).
    gyration : float
        Radius of gyration about the centre of mass, m.
    bore, rod : float
        Cylinder bore and rod diameters, m.
    arm : float
        Moment arm, m (ignored for a linear joint).
    speed : float
        Rated joint speed at full valve opening, no load, rad/s (m/s).
    loop_gain : float
        Nominal position-loop crossover K_theta * rate_max, 1/s.
    hose : float
        Dead volume per chamber (hose + manifold), m^3.
    down : float
        Angle at which the link hangs straight down, rad (``theta_down``).
    linear : bool
        True for the shoulder's linear joint.
    force_sensor : bool
        True if the valve has pressure transducers used by eq. (1) (K_F > 0);
        seed 000: "Some of the valves have pressure transducers".
    """

    name: str
    group: str
    lower: float
    upper: float
    rest: float
    mass: float
    com: float
    gyration: float
    bore: float
    rod: float
    arm: float
    speed: float
    loop_gain: float
    hose: float
    down: float = 0.0
    linear: bool = False
    force_sensor: bool = False


def _arm(side: str) -> list[Spec]:
    s = side
    # Upper arm 2.5 kg + forearm 1.5 kg + hand 0.5 kg, COM 0.28 m from the
    # shoulder with the arm straight; forearm + hand 2 kg at 0.17 m from the elbow.
    return [
        Spec(f"{s}_arm_swing", "arm", -0.7, 2.0, 0.1, 4.5, 0.28, 0.12, 0.016, 0.008, 0.05,
             4.0, 20.0, 6e-6, force_sensor=True),
        Spec(f"{s}_arm_rotate", "arm", -0.9, 0.9, 0.0, 2.0, 0.12, 0.08, 0.012, 0.006, 0.03,
             5.0, 20.0, 5e-6),
        Spec(f"{s}_arm_bend", "arm", -0.2, 1.6, 0.1, 4.5, 0.28, 0.12, 0.016, 0.008, 0.05,
             4.0, 20.0, 6e-6, force_sensor=True),
        Spec(f"{s}_elbow_bend", "arm", 0.0, 2.2, 0.4, 2.0, 0.15, 0.09, 0.016, 0.006, 0.025,
             5.0, 25.0, 5e-6),
        Spec(f"{s}_wrist_swing", "arm", -0.4, 0.4, 0.0, 0.5, 0.07, 0.04, 0.008, 0.004, 0.012,
             6.0, 30.0, 1.5e-6),
        Spec(f"{s}_wrist_rotate", "arm", -1.2, 1.2, 0.0, 0.5, 0.0, 0.04, 0.008, 0.004, 0.010,
             6.0, 30.0, 1.5e-6),
        Spec(f"{s}_wrist_bend", "arm", -0.9, 0.9, 0.0, 0.5, 0.07, 0.04, 0.008, 0.004, 0.012,
             6.0, 30.0, 1.5e-6),
    ]


_FINGERS = ("thumb", "index", "middle", "ring", "little")


def _fingers(side: str) -> list[Spec]:
    # A finger is ~20 g at 3 cm: gravity torque ~6 mN·m, next to nothing.
    return [Spec(f"{side}_{f}", "finger", -0.1, 1.5, 0.1, 0.02, 0.03, 0.01, 0.005, 0.0025,
                 0.004, 8.0, 30.0, 3e-7) for f in _FINGERS]


#: The 37 joints of seed 000 sec. III-A in table order.
SPECS: tuple[Spec, ...] = tuple([
    # Lower body: everything above the base, 45 kg with COM 0.6 m above the axis;
    # base bend/sway are inverted pendulums (hanging down at pi).
    Spec("base_bend", "lower_body", -0.25, 0.35, 0.0, 45.0, 0.60, 0.30, 0.050, 0.025, 0.10,
         1.2, 12.0, 4e-5, down=PI, force_sensor=True),
    Spec("base_sway", "lower_body", -0.25, 0.25, 0.0, 45.0, 0.60, 0.25, 0.050, 0.025, 0.10,
         1.2, 12.0, 4e-5, down=PI, force_sensor=True),
    Spec("base_rotate", "lower_body", -0.7, 0.7, 0.0, 45.0, 0.0, 0.235, 0.032, 0.016, 0.06,
         2.0, 12.0, 3e-5, force_sensor=True),
    Spec("pelvis_bend", "lower_body", -0.3, 0.5, 0.0, 38.0, 0.45, 0.28, 0.040, 0.020, 0.09,
         1.5, 12.0, 3e-5, down=PI, force_sensor=True),
    # Upper body: torso, arms and head, 34 kg with COM 0.3 m above the torso joints.
    Spec("torso_twist", "upper_body", -0.6, 0.6, 0.0, 34.0, 0.0, 0.20, 0.025, 0.012, 0.06,
         2.5, 15.0, 1.5e-5, force_sensor=True),
    Spec("torso_bend", "upper_body", -0.3, 0.6, 0.0, 34.0, 0.30, 0.24, 0.032, 0.016, 0.09,
         2.0, 15.0, 2e-5, down=PI, force_sensor=True),
    Spec("torso_sway", "upper_body", -0.35, 0.35, 0.0, 34.0, 0.30, 0.22, 0.032, 0.016, 0.09,
         2.0, 15.0, 2e-5, down=PI, force_sensor=True),
    # Shoulder shrug: a vertical linear joint lifting the 4.5 kg arm + 0.5 kg bracket.
    Spec("l_shoulder", "shoulder", 0.0, 0.04, 0.01, 5.0, 0.0, 0.0, 0.012, 0.006, 1.0,
         0.25, 20.0, 5e-6, linear=True),
    Spec("r_shoulder", "shoulder", 0.0, 0.04, 0.01, 5.0, 0.0, 0.0, 0.012, 0.006, 1.0,
         0.25, 20.0, 5e-6, linear=True),
    *_arm("l"), *_arm("r"), *_fingers("l"), *_fingers("r"),
    # Head 4 kg, COM 0.1 m above the neck joints (inverted for nod and tilt).
    Spec("head_rotate", "head", -1.0, 1.0, 0.0, 4.0, 0.0, 0.08, 0.012, 0.006, 0.025,
         5.0, 25.0, 4e-6),
    Spec("head_nod", "head", -0.5, 0.5, 0.0, 4.0, 0.10, 0.09, 0.012, 0.006, 0.03,
         4.0, 25.0, 4e-6, down=PI),
    Spec("head_tilt", "head", -0.35, 0.35, 0.0, 4.0, 0.10, 0.09, 0.012, 0.006, 0.03,
         4.0, 25.0, 4e-6, down=PI),
    # Jaw 0.15 kg at 5 cm; gravity opens it (hangs at +pi/2 from closed).
    Spec("mouth", "mouth", -0.05, 0.4, 0.0, 0.15, 0.05, 0.02, 0.006, 0.003, 0.010,
         6.0, 30.0, 8e-7, down=PI / 2),
])

#: Column order of joints.csv.
COLUMNS = ("name", "group", "degradable", "linear", "theta_min", "theta_max", "theta0",
           "J", "r", "tau_g", "theta_down", "b_visc", "tau_coulomb", "omega_coulomb",
           "k_stop", "d_stop", "A_a", "A_b", "V_dead_a", "V_dead_b", "C_leak", "K_check", "Q_rated",
           "theta_noise", "theta_quant", "force_noise", "h_int",
           "K_theta", "K_dtheta", "K_F", "f_vel", "v_max")


def rated_speed(Q_rated: float, A_a: float, r: float, p_s: float = P_SUPPLY,
                dp_rated: float = DP_RATED) -> float:
    """No-load joint speed at full valve opening, rad/s (m/s if r = 1).

    Parameters
    ----------
    Q_rated : float
        Valve rated flow per metering edge, m^3/s.
    A_a : float
        Cap-side piston area, m^2.
    r : float
        Moment arm, m (1 for a linear joint).
    p_s : float
        Supply pressure, Pa.
    dp_rated : float
        Pressure drop at which Q_rated is rated, Pa.

    Notes
    -----
    Orifice law Q = Q_rated sqrt(dp / dp_rated) with half the supply pressure
    across each metering edge when the load pressure is zero.

    >>> round(rated_speed(3.333e-5, 2.011e-4, 0.025), 2)
    5.13
    """
    return Q_rated * math.sqrt(0.5 * p_s / dp_rated) / (A_a * r)


def derive(spec: Spec) -> dict[str, object]:
    """The joints.csv row of one joint.

    Parameters
    ----------
    spec : Spec
        Physical description, SI.

    Returns
    -------
    dict
        Column name -> value (see :data:`COLUMNS`).

    >>> row = derive(SPECS[0])
    >>> row["name"], round(row["tau_g"]), round(row["J"], 1)
    ('base_bend', 265, 20.2)
    """
    s = spec
    r = 1.0 if s.linear else s.arm
    a_a = PI / 4 * s.bore**2
    a_b = a_a - PI / 4 * s.rod**2
    stall = P_SUPPLY * a_a * r                       # N·m (N)
    if s.linear:
        J, tau_g = s.mass, s.mass * G                 # kg, N (weight along the joint)
    else:
        J, tau_g = s.mass * (s.com**2 + s.gyration**2), s.mass * G * s.com
    span = s.upper - s.lower
    q_rated = s.speed * a_a * r / math.sqrt(0.5 * P_SUPPLY / DP_RATED)
    quant = span / 4096.0                             # 12-bit potentiometer/LVDT over the range
    row = {
        "name": s.name, "group": s.group,
        # Wear on the 26 joints other than fingers and mouth (seed 000 sec. V-A).
        "degradable": "true" if s.group not in ("finger", "mouth") else "false",
        "linear": 1 if s.linear else 0,
        "theta_min": s.lower, "theta_max": s.upper, "theta0": s.rest,
        "J": J, "r": r, "tau_g": tau_g, "theta_down": s.down,
        # Seals and linkage: viscous ~ J * 1/s, Coulomb ~ 2 % of stall torque.
        # Seals and linkage: viscous ~ J * 1/s, Coulomb ~ 2 % of stall torque,
        # smoothed over 1 % of the rated speed.
        "b_visc": 0.8 * J, "tau_coulomb": 0.02 * stall, "omega_coulomb": 0.01 * s.speed,
        "k_stop": 100.0 * stall, "d_stop": 0.25 * stall,
        "A_a": a_a, "A_b": a_b, "V_dead_a": s.hose, "V_dead_b": s.hose,
        # Piston seals and check valves scale with the valve: cross-piston
        # leakage 1e-13 m^3/(s Pa) on the 2 L/min elbow valve (HydraulicJoint
        # default), check valves passing the rated flow at 0.5 MPa beyond
        # tank/supply.
        "C_leak": 3e-9 * q_rated, "K_check": 2e-6 * q_rated,
        "Q_rated": q_rated,
        "theta_noise": 0.4 * quant, "theta_quant": quant,
        "force_noise": 0.0025 * P_SUPPLY * a_a,      # 0.25 % of stall force
        "K_theta": s.loop_gain / s.speed,
        "K_dtheta": 0.1 / s.speed,                    # 10 % velocity damping of the loop
        "K_F": 0.05 / (P_SUPPLY * a_a) if s.force_sensor else 0.0,  # 5 % valve at stall
        "f_vel": 30.0,                                # velocity low-pass of sec. III-B, Hz
        "v_max": 1.0,
    }
    # The HydraulicJoint's own substep rule for its default (Rodas3) integrator.
    row["h_int"] = stable_substep(row, STEP)
    return row


def _fmt(value: object, column: str = "") -> str:
    if column == "h_int":
        # full precision: the FMU takes ceil(dt/h_int) substeps, and 1 ms/3
        # rounded to 8 digits would ask for a fourth one
        return repr(float(value))
    if isinstance(value, float):
        return f"{value:.8g}"
    return str(value)


def table_text() -> str:
    """joints.csv as text: a comment header, the column row, one row per joint."""
    out = io.StringIO()
    out.write("# Generated by `python -m plants.humanoid.sizing` from plants/humanoid/sizing.py;"
              " SI units (rad or m, kg.m2 or kg, N.m or N). See README.md.\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(COLUMNS)
    for spec in SPECS:
        row = derive(spec)
        w.writerow([_fmt(row[c], c) for c in COLUMNS])
    return out.getvalue()


def main(argv: list[str] | None = None) -> int:
    """Write joints.csv next to this module (or to the path given)."""
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else Path(__file__).with_name("joints.csv")
    path.write_text(table_text())
    print(f"wrote {path} ({len(SPECS)} joints)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
