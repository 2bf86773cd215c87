"""Parameter presets of the ``HydraulicJoint`` FMU and matching valve gains.

Three joints of the 37-joint humanoid of seed 000 (section III-A) that span
its range: the torso bend (large actuator, several kg·m², the weight of the
upper body), an elbow bend and a finger (tiny actuator, 1e-5 kg·m², almost no
gravity). The paper gives only the supply pressure (600 psi) and the sensor
types; every other number is a plausible choice for a human-size
animatronic figure at 600 psi, derived in ``README.md`` (same folder) from a
bore, a stroke, a moment arm and a valve rated flow.

All values are SI (rad, m, kg·m², N·m, Pa, m³/s). Keys are the FMU variable
names of ``model.c``; anything not listed keeps the FMU default (which is the
elbow).

>>> from plants.hydraulic_joint.presets import PRESETS
>>> sorted(PRESETS)
['elbow', 'finger', 'torso_bend']
>>> elbow = PRESETS["elbow"]
>>> round(elbow.plant["p_s"] / 1e6, 3), elbow.valve["K_theta"]
(4.137, 6.0)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

#: Supply pressure of the humanoid, 600 psi (seed 000, section III-A), Pa.
SUPPLY_PRESSURE = 600 * 6894.757293168

#: Effective bulk modulus of mineral oil (about 1.4 GPa) halved for hose
#: compliance and entrained air, Pa.
BULK_MODULUS = 7e8

#: Rated pressure drop per metering edge of the servo valves: catalogue flows
#: are given at 1000 psi across the valve, i.e. two edges of 500 psi, Pa.
RATED_DROP = 500 * 6894.757293168

#: Check-valve pole beta*K_check/V_dead, 1/s: K_check of every preset is
#: chosen so that this is 1.5e5 (RK4 with h_int = 1e-5 s stays stable, and the
#: pressure excursion past tank or supply is (piston flow)/K_check, well
#: under 2 % of the supply pressure in the tests).
CHECK_POLE = 1.5e5


def _circle(d):
    return math.pi * d * d / 4.0


@dataclass(frozen=True)
class JointPreset:
    """One documented joint: plant parameters and default valve-controller gains.

    Attributes
    ----------
    name : str
        Preset name (``torso_bend``, ``elbow``, ``finger``).
    plant : Mapping[str, float]
        ``HydraulicJoint`` parameters by FMU variable name, SI.
    valve : Mapping[str, float]
        ``ValveController`` parameters of eq. (1) of seed 000: ``K_theta``
        1/rad, ``K_dtheta`` s/rad, ``K_F`` 1/N, ``f_vel`` Hz, ``v_max`` 1.
    step : float
        Position step used to check the tracking response, rad; small enough
        that the valve command stays unsaturated.
    """

    name: str
    plant: Mapping[str, float]
    valve: Mapping[str, float]
    step: float


def _preset(name, plant, valve, step):
    plant = dict(plant)
    plant.setdefault("K_check", CHECK_POLE * min(plant["V_dead_a"], plant["V_dead_b"]) / BULK_MODULUS)
    return JointPreset(name, MappingProxyType(plant), MappingProxyType(dict(valve)), step)


_COMMON = {"p_s": SUPPLY_PRESSURE, "p_t": 0.0, "beta": BULK_MODULUS, "dp_rated": RATED_DROP}

#: Torso bend: upper body 25 kg with its centre of mass 0.35 m above the
#: joint; 32/16 mm cylinder on a 60 mm arm; 6 L/min valve.
TORSO_BEND = _preset("torso_bend", {
    **_COMMON, "linear": 0.0, "J": 4.0, "r": 0.06,
    "theta_min": -0.4, "theta_max": 0.6, "theta0": 0.0, "omega0": 0.0,
    "tau_g": 25.0 * 9.81 * 0.35, "theta_down": math.pi,
    "b_visc": 5.0, "tau_coulomb": 5.0, "omega_coulomb": 0.01,
    "k_stop": 2e5, "d_stop": 500.0,
    "A_a": _circle(0.032), "A_b": _circle(0.032) - _circle(0.016),
    "V_dead_a": 1.5e-5, "V_dead_b": 1.5e-5, "C_leak": 2e-13,
    "Q_rated": 1e-4, "dp_lam": 2e4, "o_leak": 0.005, "f_valve": 60.0, "zeta_valve": 0.7,
    "theta_noise": 2e-4, "theta_quant": 5e-4, "force_noise": 8.0, "seed": 1.0, "h_int": 1e-5,
}, {"K_theta": 8.0, "K_dtheta": 0.02, "K_F": 2e-5, "f_vel": 30.0, "v_max": 1.0}, 0.05)

#: Elbow bend: forearm and hand 2 kg at 0.15 m; 16/6 mm cylinder on a 25 mm
#: arm; 2 L/min valve. These are the FMU defaults.
ELBOW = _preset("elbow", {
    **_COMMON, "linear": 0.0, "J": 0.06, "r": 0.025,
    "theta_min": 0.0, "theta_max": 2.2, "theta0": 1.0, "omega0": 0.0,
    "tau_g": 2.0 * 9.81 * 0.15, "theta_down": -math.pi / 2,
    "b_visc": 0.05, "tau_coulomb": 0.3, "omega_coulomb": 0.01,
    "k_stop": 2000.0, "d_stop": 5.0,
    "A_a": _circle(0.016), "A_b": _circle(0.016) - _circle(0.006),
    "V_dead_a": 3e-6, "V_dead_b": 3e-6, "C_leak": 1e-13,
    "Q_rated": 3.333e-5, "dp_lam": 2e4, "o_leak": 0.005, "f_valve": 80.0, "zeta_valve": 0.7,
    "theta_noise": 2e-4, "theta_quant": 5e-4, "force_noise": 2.0, "seed": 1.0, "h_int": 1e-5,
}, {"K_theta": 6.0, "K_dtheta": 0.005, "K_F": 2e-5, "f_vel": 30.0, "v_max": 1.0}, 0.05)

#: Finger: 20 g phalanx at 25 mm; 6/3 mm cylinder on a 5 mm arm; 0.2 L/min
#: valve.
FINGER = _preset("finger", {
    **_COMMON, "linear": 0.0, "J": 1e-5, "r": 0.005,
    "theta_min": 0.0, "theta_max": 1.5, "theta0": 0.5, "omega0": 0.0,
    "tau_g": 0.02 * 9.81 * 0.025, "theta_down": -math.pi / 2,
    "b_visc": 1e-4, "tau_coulomb": 0.01, "omega_coulomb": 0.05,
    "k_stop": 10.0, "d_stop": 0.01,
    "A_a": _circle(0.006), "A_b": _circle(0.006) - _circle(0.003),
    "V_dead_a": 3e-7, "V_dead_b": 3e-7, "C_leak": 1e-14,
    "Q_rated": 3.333e-6, "dp_lam": 2e4, "o_leak": 0.005, "f_valve": 100.0, "zeta_valve": 0.7,
    "theta_noise": 2e-4, "theta_quant": 5e-4, "force_noise": 0.3, "seed": 1.0, "h_int": 1e-5,
}, {"K_theta": 2.0, "K_dtheta": 0.002, "K_F": 1e-3, "f_vel": 30.0, "v_max": 1.0}, 0.1)

#: All presets by name.
PRESETS: Mapping[str, JointPreset] = MappingProxyType(
    {p.name: p for p in (TORSO_BEND, ELBOW, FINGER)})
