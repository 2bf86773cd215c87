"""Substep rule of the HydraulicJoint's default integrator (Rodas3).

``model.c`` integrates with the linearly implicit Rodas3 (``integrator`` = 1,
the default; README.md, section Numerics). It is L-stable, so the stiff real
poles (chamber pressure through the laminar orifice region and the check
valves, up to ~4e4 1/s in ``plants/humanoid/joints.csv``; the sticking tanh
friction) no longer bound the substep. What bounds it is accuracy on the two
oscillatory modes: the hydraulic/end-stop resonance ``w_mech`` and the spool
``w_valve``. :func:`stable_substep` returns the largest equal substep of the
communication step that keeps ``w_mech h <= REACH_MECH`` and
``w_valve h <= REACH_VALVE``; ``initialize`` refuses twice these reaches.

The reaches were chosen on the 2 s valve-command run of
``tests/test_hydraulic_joint.py`` (pulses and a 1-11 Hz chirp), measured by
``python -m plants.hydraulic_joint.bench.substep_bench``: with them the
maximum theta error against RK4 at 1e-6 s stays below 3 % of each joint's
position-sensor quantization step ``theta_quant`` on all 37 joints and the
three presets (numbers in README.md).
"""
from __future__ import annotations

import math
from typing import Mapping

#: FMU defaults (model.c) of the parameters the rule reads, SI.
DEFAULTS = {"linear": 0.0, "J": 0.06, "r": 0.025, "beta": 7e8, "A_a": 2.011e-4, "A_b": 1.728e-4,
            "V_dead_a": 3e-6, "V_dead_b": 3e-6, "k_stop": 2000.0, "f_valve": 80.0,
            "zeta_valve": 0.7}

#: w_mech * h kept by the rule on the hydraulic/end-stop resonance, 1.
REACH_MECH = 0.55
#: w_valve * h kept by the rule on the spool mode, 1.
REACH_VALVE = 1.0
#: Communication step of the 1 kHz lower level (seed 000 sec. III-B), s.
STEP = 1e-3


def oscillatory_rates(params: Mapping[str, float]) -> tuple[float, float]:
    """The two modes the Rodas3 substep must resolve, rad/s.

    Parameters
    ----------
    params : Mapping[str, float]
        HydraulicJoint parameters (SI); missing ones take the FMU defaults.

    Returns
    -------
    w_mech : float
        ``sqrt((k_hyd + k_stop) / J)``, rad/s, with the hydraulic stiffness
        ``k_hyd = r^2 beta max(A_a^2/V_dead_a, A_b^2/V_dead_b)`` (N·m/rad;
        ``r`` = 1 for a linear joint): the piston on its oil columns, the end
        stop in contact.
    w_valve : float
        ``2 pi f_valve (1 + zeta_valve)``, rad/s: the spool poles' bound.

    Notes
    -----
    The same expressions as the check in ``model.c``'s ``initialize``.

    >>> w_mech, w_valve = oscillatory_rates({})
    >>> round(w_mech), round(w_valve)
    (363, 855)
    """
    p = {**DEFAULTS, **params}
    ra = 1.0 if p["linear"] else p["r"]
    k_hyd = ra ** 2 * p["beta"] * max(p["A_a"] ** 2 / p["V_dead_a"], p["A_b"] ** 2 / p["V_dead_b"])
    return math.sqrt((k_hyd + p["k_stop"]) / p["J"]), 2 * math.pi * p["f_valve"] * (1 + p["zeta_valve"])


def stable_substep(params: Mapping[str, float], step: float = STEP) -> float:
    """Substep ``h_int`` for the Rodas3 integrator (``integrator`` = 1), s.

    Parameters
    ----------
    params : Mapping[str, float]
        HydraulicJoint parameters (SI); missing ones take the FMU defaults.
    step : float
        Communication step, s.

    Returns
    -------
    float
        ``step / n`` with the fewest ``n`` that keeps ``w_mech h <=
        REACH_MECH`` and ``w_valve h <= REACH_VALVE`` (see
        :func:`oscillatory_rates`).

    Notes
    -----
    Replaces, for ``integrator`` = 1, the RK4 stability bound of
    ``plants/humanoid/sizing.py::fastest_rate`` (there the real pressure pole,
    not an oscillatory mode, sets h).

    >>> stable_substep({})                      # the elbow defaults: one substep
    0.001
    >>> round(1e-3 / stable_substep({"J": 2e-5, "r": 0.004, "A_a": 1.9635e-5,
    ...     "A_b": 1.4726e-5, "V_dead_a": 3e-7, "V_dead_b": 3e-7, "k_stop": 32.5}))
    3
    """
    if not step > 0.0:
        raise ValueError(f"step = {step!r} s must be > 0")
    w_mech, w_valve = oscillatory_rates(params)
    n = max(1, math.ceil(step * max(w_mech / REACH_MECH, w_valve / REACH_VALVE) * (1.0 - 1e-12)))
    return step / n
