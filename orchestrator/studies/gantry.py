"""The Gantry-Tau study of seed 001 (Wallen et al.): blocks, stages and figures.

Registered here (see ``orchestrator/README.md`` for the interfaces):

* stage ``gantry_properties``: sections 3-4 on the simulated robot: the
  nominal square at 10 and 100 mm/s (Fig. 4), repeatability (Fig. 7, eq.
  (2)), the motor ARX models from 1/1.5/2 mm steps with all motors moving
  (eq. (3), Fig. 8), black-box tool models from PRBS data (the roles of
  eq. (4) and (5)) and from the square (eq. (6)), the accelerometer residual
  covariance ``R2`` and the estimation errors of Fig. 10. Its output
  ``tables`` is the nominal command, the first trial of every case.
* block ``gantry_ilc``: one case of section 7 (1: motor angles, 2a:
  complementary estimate, 2b: Kalman estimate, 3: measured tool position);
  the Q/L update of eq. (8)-(10), (18)-(22); prints sigma-bar (17) and rho
  (16) of the lifted iteration matrix when the campaign starts; after every
  trial the measure (31) on the motor and the tool side.
* stage ``gantry_report``: Table 1 analogue, Fig. 12/16/22 curves, tool paths
  (Fig. 15/20/24), estimation errors (Fig. 10), ``report.md``.
* figure ``gantry_case`` for ``cosim report`` of one case's run directory.

Units: SI inside (m, rad, s); mm and um only in figures and the report,
labelled. The ILC runs at the rate of the command source (250 Hz, Ts = 4 ms).

Choices where the paper is silent (the plant's are in plants/gantry_tau/README.md):

* delay: ``ref_delay = 1`` sample in the CascadePPI FMUs (reference
  communication); with the cascade's own lag the ARX delay search of section
  4.1 then selects nk = 5, the delay of eq. (3) that L = 0.9 q^5 compensates.
* identification: steps of 1/1.5/2 mm in x (both motors) up and back down;
  the 1.5 mm down step validates (Fig. 8). PRBS of 1 mm on each motor
  reference, 8 samples per bit and a 10 Hz low-pass (the torque stays below
  its limit while the 7-12 Hz modes are excited), its derivative on the
  velocity reference (the ILC channel). Black-box models are SISO output-error
  fits on the diagonal, with the paper's orders: (5) nf = nb = 7, (4) 6,
  (6) 10; (4)-(5) from PRBS, (6) from the nominal square as in the paper.
* Kalman filter: one per axis on the diagonal of (6); accelerometer mean
  removed (the tool rests at both ends), acc_lag = 1; R2 from the residual of
  the open-loop model (27), r of R1 = r I from a grid by least error on the
  nominal square.
* cases 2-3: the ILC signal is tool-side (x, y) and enters the motor
  references through the rigid inverse kinematics; Q is :func:`robust_qbar`
  (learning up to 30 Hz, capped where the model gives |1 - L G| > 1).
* sigma-bar and rho are computed on the samples where Q_w > 0 (the paper's
  "fully learned part plus twice the weighting vector").
"""
from __future__ import annotations

import copy
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from orchestrator.registry import BlockOutput, register_block, register_figure, register_stage

# ILC choices of the paper (section 7-8) used as defaults of the block settings
PAPER = {
    "gamma": 0.9, "delta": 5, "tukey_r": 100, "tukey_alpha": 0.95,
    "case1_cutoff_hz": 10.0, "q_order": 2, "learn_up_to_hz": 30.0,
    "complementary_hz": (4.5, 2.625),
    "table1": {"1": (13.3, 36.1), "2a": (12.6, 23.9), "2b": (13.3, 25.2), "3": (10.3, 24.9)},
    "sigma": {"1": "0.90-0.93", "2a": "0.86", "2b": "0.93", "3": "0.95"},
}
CASES = ("1", "2a", "2b", "3")
CASE_TITLE = {"1": "Case 1 (motor angles)", "2a": "Case 2A (complementary filter)",
              "2b": "Case 2B (Kalman filter)", "3": "Case 3 (measured tool position)"}


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------
# the mechanism's parameters, the reference path and the commands


def gantry_params(scenario, unit: str = "gantry"):
    """:class:`GantryParams` of the scenario's gantry unit (its constant parameters).

    Parameters
    ----------
    scenario : orchestrator.scenario.Scenario
        Loaded scenario.
    unit : str
        Name of the gantry unit.
    """
    from dataclasses import fields

    from plants.gantry_tau.params import GantryParams
    if unit not in scenario.units:
        raise ValueError(f"gantry study: the scenario has no unit '{unit}' "
                         f"(units: {', '.join(scenario.units)})")
    spec = scenario.units[unit]
    known = {f.name for f in fields(GantryParams)}
    vals = {k: v.value for k, v in spec.parameters.items() if k in known and v.value is not None}
    return GantryParams.from_mapping(vals, where=f"units.{unit}.parameters")


@dataclass
class Reference:
    """The tool reference r and the motor reference r_y of one path (SI).

    Attributes
    ----------
    path : plants.gantry_tau.trajectory.SquarePath
        Tool path at the ILC rate.
    kin : plants.gantry_tau.kinematics.Kinematics
        Rigid kinematics of the scenario's mechanism.
    r, rd : numpy.ndarray
        Tool position (m) and velocity (m/s), shape (n, 2).
    ry, ryd : numpy.ndarray
        Motor angle (rad) and velocity (rad/s) references, shape (n, 2).
    """

    path: object
    kin: object
    r: np.ndarray
    rd: np.ndarray
    ry: np.ndarray
    ryd: np.ndarray

    @property
    def n(self) -> int:
        return self.path.n


def make_reference(scenario, path_settings: dict | None, fs: float) -> Reference:
    """The square path of section 3.1 and its rigid-IK motor references.

    Parameters
    ----------
    scenario : Scenario
        Gives the mechanism parameters (kinematics).
    path_settings : dict
        Keyword arguments of :func:`plants.gantry_tau.trajectory.square_path`
        (speed m/s, a_max m/s^2, dwell s, ...).
    fs : float
        Sample rate, Hz (the command source's rate).
    """
    from plants.gantry_tau.kinematics import Kinematics
    from plants.gantry_tau.trajectory import square_path
    p = gantry_params(scenario)
    kin = Kinematics(p.link_length, p.track_y, p.plate_e, p.rho)
    ps = dict(path_settings or {})
    bad = set(ps) - {"side", "speed", "a_max", "dwell", "rounds", "rest_before", "rest_after",
                     "learn_sides"}
    if bad:
        raise ValueError(f"gantry path settings: unknown key(s) {sorted(bad)}; valid: side, "
                         f"speed, a_max, dwell, rounds, rest_before, rest_after, learn_sides")
    if "learn_sides" in ps:
        ps["learn_sides"] = tuple(ps["learn_sides"])
    path = square_path(fs=fs, **ps)
    r = np.column_stack([path.x, path.y])
    rd = np.column_stack([path.vx, path.vy])
    ry, ryd = path.motor_refs(kin)
    return Reference(path, kin, r, rd, ry, ryd)


def command_table(system, q: np.ndarray, qd: np.ndarray, source: str = "command") -> np.ndarray:
    """Table of the command source from motor angle/velocity references.

    Parameters
    ----------
    system : orchestrator.system.System
        Gives the column order of the source (ports q_ref1, q_ref2, qd_ff1, qd_ff2).
    q, qd : numpy.ndarray
        Motor angle (rad) and velocity (rad/s) references, shape (n, 2).
    """
    cols = [p for p, _ in system.source_columns(source)]
    want = {"q_ref1": q[:, 0], "q_ref2": q[:, 1], "qd_ff1": qd[:, 0], "qd_ff2": qd[:, 1]}
    missing = sorted(set(want) - set(cols))
    if missing:
        raise ValueError(f"gantry study: source '{source}' lacks port(s) {missing} "
                         f"(has {', '.join(cols)})")
    return np.column_stack([want[c] if c in want else np.zeros(len(q)) for c in cols])


def tool_command(ref: Reference, u: np.ndarray, fs: float):
    """Motor references for the tool reference plus a tool-side ILC signal.

    The ILC signal u (m) is added to the tool reference and mapped by the
    rigid inverse kinematics to the motor-angle reference; its derivative
    goes to the velocity reference (section 2.2).
    """
    p = ref.r + u
    pd = ref.rd + np.gradient(u, 1.0 / fs, axis=0)
    q = np.column_stack(ref.kin.inverse(p[:, 0], p[:, 1]))
    qd = np.column_stack(ref.kin.motor_rates(p[:, 0], p[:, 1], pd[:, 0], pd[:, 1]))
    return q, qd


def motor_command(ref: Reference, u: np.ndarray, fs: float):
    """Motor references plus a motor-side ILC signal u (rad) and its derivative."""
    return ref.ry + u, ref.ryd + np.gradient(u, 1.0 / fs, axis=0)


def signals_of(result, names: dict, n: int) -> dict:
    """Recorded signals by role, cut to the reference length n (rows at the ILC rate)."""
    out = {}
    for role, sig in names.items():
        if sig not in result.signals:
            raise ValueError(f"gantry study: signal '{sig}' is not recorded "
                             f"(recorded: {', '.join(sorted(result.signals))})")
        s = np.asarray(result.signals[sig], float)
        if len(s) < n:
            raise ValueError(f"gantry study: '{sig}' has {len(s)} samples, the reference {n}: "
                             f"record it at the command rate and make duration_s cover the path")
        out[role] = s[:n]
    return out


DEFAULT_SIGNALS = {"q1": "gantry.q1", "q2": "gantry.q2", "gx": "gantry.gauge_x",
                   "gy": "gantry.gauge_y", "ax": "gantry.acc_x", "ay": "gantry.acc_y"}


def measured(result, n: int, kin, names: dict | None = None) -> dict:
    """Motor angles q (n,2), kinematic tool position zkin (n,2), gauges z (n,2),
    accelerometer acc (n,2) of one trial, SI."""
    s = signals_of(result, names or DEFAULT_SIGNALS, n)
    q = np.column_stack([s["q1"], s["q2"]])
    zk = np.column_stack(kin.forward(q[:, 0], q[:, 1]))
    return {"q": q, "zkin": zk, "z": np.column_stack([s["gx"], s["gy"]]),
            "acc": np.column_stack([s["ax"], s["ay"]])}


# ---------------------------------------------------------------------------------------
# experiments of sections 3-4


def _run(ctx, system, index: int, q: np.ndarray, qd: np.ndarray):
    res = ctx.run_trial(system, index, {"command": command_table(system, q, qd)})
    if res.status != "ok":
        raise RuntimeError(f"trial {index} failed: {res.error}")
    return res


def smooth_prbs(n: int, fs: float, amplitude: float, samples_per_bit: int, cutoff_hz: float,
                seed: int) -> np.ndarray:
    """PRBS of +-amplitude, low-passed (causal 2nd-order Butterworth) to set its
    frequency content ("adjustable frequency content", section 4.2).

    Parameters
    ----------
    n : int
        Samples.
    fs : float
        Sample rate, Hz.
    amplitude : float
        PRBS level, unit of the signal (m: 1 mm on each motor, tool side).
    samples_per_bit : int
        Clock divider, samples.
    cutoff_hz : float
        Low-pass cutoff, Hz.
    seed : int
        Selects the sequence.

    Examples
    --------
    >>> x = smooth_prbs(2000, 250.0, 1e-3, 8, 10.0, seed=1)
    >>> bool(np.abs(x).max() < 1.3e-3), bool(abs(x.mean()) < 1e-4)
    (True, True)
    """
    from scipy import signal
    from controllers.identification.excitation import prbs
    x = prbs(n, amplitude=amplitude, offset=0.0, samples_per_bit=samples_per_bit, seed=seed)
    sos = signal.butter(2, cutoff_hz, fs=fs, output="sos")
    return signal.sosfilt(sos, x)


PROPERTY_KEYS = {
    "path": "square path settings (square_path keyword arguments), SI",
    "slow_speed": "programmed speed of the slow run of Fig. 4a, m/s",
    "repeat": "number of identical nominal runs for Fig. 7",
    "step_amplitudes": "tool x steps of section 4.1, m (all motors move)",
    "step_times": "[up, down] times of the steps, s",
    "prbs_amplitude": "PRBS amplitude on each motor reference, m (tool side)",
    "prbs_samples_per_bit": "PRBS clock divider, samples",
    "prbs_cutoff_hz": "low-pass setting the PRBS frequency content, Hz",
    "prbs_trials": "number of PRBS experiments (different sequences)",
    "motor_model": "{na, nb, nk_candidates} of the motor ARX models, eq. (3)",
    "tool_model": "{nf, nb, nk} of the OE model r -> z (role of eq. (5))",
    "ref_kin_model": "{nf, nb, nk} of the OE model r -> z_kin (role of eq. (4))",
    "kin_model": "{nf, nb, nk} of the OE model z_kin -> z (role of eq. (6))",
    "kin_model_from": "data of model (6): 'square' (the paper) or 'prbs'",
    "complementary_hz": "cutoffs of the complementary filter G, [x, y] Hz, eq. (24)",
    "kalman_r_grid": "candidate process-noise factors r of R1 = r I (eq. (28)), searched",
    "signals": "role -> recorded signal name (q1, q2, gx, gy, ax, ay)",
}


def _steps(ref: Reference, n: int, fs: float, amp: float, times) -> tuple:
    """Motor references of a tool x step of ``amp`` (m) up at times[0], down at times[1]."""
    t = np.arange(n) / fs
    x = np.where((t >= times[0]) & (t < times[1]), amp, 0.0)
    q = np.column_stack(ref.kin.inverse(x, np.zeros(n)))
    return q, np.zeros_like(q)


def run_experiments(ctx, settings: dict) -> dict:
    """Run the experiments of sections 3-4 on the scenario's system.

    Returns
    -------
    dict
        Per experiment the command (rad) and the measured signals (see
        :func:`measured`), keys ``fast`` (list over repeats), ``slow``,
        ``steps`` (list over amplitudes), ``prbs`` (list), plus ``ref_fast``,
        ``ref_slow`` (:class:`Reference`) and ``fs``.
    """
    scen = ctx.scenario
    fs = float(scen.sources["command"].rate)
    names = settings.get("signals") or DEFAULT_SIGNALS
    ref = make_reference(scen, settings.get("path"), fs)
    slow_path = dict(settings.get("path") or {})
    slow_path["speed"] = float(settings.get("slow_speed", 0.01))
    ref_slow = make_reference(scen, slow_path, fs)
    system = ctx.build_system()
    try:
        n = int(round(float(scen.duration_s) * fs))
        if ref_slow.n > n + 1:
            raise ValueError(f"gantry_properties: duration_s = {float(scen.duration_s)} s is "
                             f"shorter than the slow path ({ref_slow.n / fs:.2f} s); raise it "
                             f"in the stage's overrides")
        out = {"fs": fs, "ref_fast": ref, "ref_slow": ref_slow}
        idx = 0

        def go(q, qd, m):
            nonlocal idx
            res = _run(ctx, system, idx, q, qd)
            idx += 1
            d = measured(res, m, ref.kin, names)
            d["q_cmd"] = q[:m]
            for k in ("axis1.torque", "axis2.torque"):
                if k in res.signals:
                    d.setdefault("torque", []).append(np.asarray(res.signals[k][:m]))
            if "torque" in d:
                d["torque"] = np.column_stack(d["torque"])
            return d

        out["fast"] = [go(ref.ry, ref.ryd, ref.n) for _ in range(int(settings.get("repeat", 5)))]
        out["slow"] = go(ref_slow.ry, ref_slow.ryd, ref_slow.n)
        # down step 0.2 s after mid-record: each half starts at rest (the halves are
        # separate identification / validation records)
        times = settings.get("step_times", [0.2, 0.5 * float(scen.duration_s) + 0.2])
        out["steps"] = []
        for amp in settings.get("step_amplitudes", [0.001, 0.0015, 0.002]):
            q, qd = _steps(ref, n, fs, float(amp), times)
            d = go(q, qd, n)
            d["amplitude"] = float(amp)
            out["steps"].append(d)
        out["prbs"] = []
        amp = float(settings.get("prbs_amplitude", 0.001))
        # 8 samples per bit (31 Hz clock) and a 10 Hz low-pass keep the torque below
        # its limit while exciting the 7-12 Hz modes (1 mm on each motor, section 4.2)
        spb = int(settings.get("prbs_samples_per_bit", 8))
        fc = float(settings.get("prbs_cutoff_hz", 10.0))
        for j in range(int(settings.get("prbs_trials", 2))):
            # a different PRBS on each motor reference, tool-side amplitude -> motor angle
            dq = np.column_stack([smooth_prbs(n, fs, amp, spb, fc, seed=100 * j + 1 + i)
                                  for i in range(2)]) / ref.kin.rho
            dq[: int(0.2 * fs)] = 0.0                   # start at rest
            q = dq
            qd = np.gradient(dq, 1.0 / fs, axis=0)
            d = go(q, qd, n)
            d["r"] = np.column_stack(ref.kin.forward(q[:, 0], q[:, 1]))
            out["prbs"].append(d)
        return out
    finally:
        system.close()


def impulse_resonances(scenario) -> dict:
    """Section 4.2 impulse test on the scenario's mechanism (braked motors), Hz."""
    from plants.gantry_tau.impulse import impulse_test
    p = gantry_params(scenario)
    return {ax: impulse_test(ax, p).frequency for ax in ("x", "y")}


# ---------------------------------------------------------------------------------------
# identification (controllers.identification): eq. (3) and the roles of (4)-(6)


def _pm(m) -> dict:
    """A PolynomialModel as JSON-able lfilter coefficients (powers of q^-1)."""
    b, a = m.ba()
    return {"b": b.tolist(), "a": a.tolist(), "nk": int(m.nk), "nb": int(m.b.size),
            "na": int(m.a.size - 1), "structure": m.structure,
            "residual_rms": float(m.residual_rms)}


def _fit_percent(y, y_model) -> float:
    """Normalised fit 100 (1 - |y - y_m| / |y - mean y|), % (System Identification Toolbox)."""
    y = np.asarray(y, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_model) / np.linalg.norm(y - y.mean())))


def identify_motor_models(steps: list, fs: float, na: int = 1, nb: int = 1,
                          nk_candidates=range(1, 11)) -> list:
    """ARX motor models (eq. (3)) from the step experiments of section 4.1.

    Each experiment steps up and back down; the up and down halves are
    separate records. All records except the down step of the middle
    amplitude (1.5 mm) identify; that one validates, as in Fig. 8.

    Parameters
    ----------
    steps : list of dict
        Step experiments (``q_cmd``, ``q``: (n, 2), rad).
    fs : float
        Sample rate, Hz.
    na, nb : int
        ARX orders (paper: 1, 1).
    nk_candidates : iterable of int
        Delays tried; the least residual wins (paper: nk = 5).

    Returns
    -------
    list of dict
        Per motor: ``b``, ``a`` (lfilter, powers of q^-1), ``nk``, ``fit_validation`` (%).
    """
    from controllers.identification import select_delay
    out = []
    mid = len(steps) // 2
    for i in range(2):
        ident, val = [], None
        for j, d in enumerate(steps):
            u, y = d["q_cmd"][:, i], d["q"][:, i]
            half = len(u) // 2
            ident.append((y[:half], u[:half]))
            if j == mid:
                val = (y[half:], u[half:])
            else:
                ident.append((y[half:], u[half:]))
        m = select_delay([y for y, _ in ident], [u for _, u in ident], na=na, nb=nb,
                         nk_candidates=list(nk_candidates), dt=1.0 / fs)
        rec = _pm(m)
        if val is not None:
            # validate on deviations from the level before the down step
            y0, u0 = val[0][0], val[1][0]
            rec["fit_validation"] = _fit_percent(val[0] - y0, m.simulate(val[1] - u0))
        rec["pole"] = float(-m.a[1]) if m.a.size == 2 else None
        rec["static_gain"] = float(m.static_gain)
        out.append(rec)
    return out


def identify(data: dict, s: dict) -> dict:
    """Models of sections 4.1-4.2 and the estimator tuning of section 6.

    Returns
    -------
    dict
        ``motor_models`` (eq. (3)), ``tool_models`` with ``ref_to_tool`` (role
        of (5)), ``ref_to_kin`` (role of (4)) and ``kin_to_tool`` (role of (6)),
        per axis; ``kalman`` tuning and ``estimation_rms``.
    """
    from controllers.identification import oe
    fs = data["fs"]
    mm = dict(s.get("motor_model") or {})
    out = {"motor_models": identify_motor_models(
        data["steps"], fs, int(mm.get("na", 1)), int(mm.get("nb", 1)),
        mm.get("nk_candidates", range(1, 11)))}
    tm = {"nf": 7, "nb": 7, "nk": 1, **(s.get("tool_model") or {})}
    km = {"nf": 6, "nb": 6, "nk": 1, **(s.get("ref_kin_model") or {})}
    sq = {"nf": 10, "nb": 10, "nk": 1, **(s.get("kin_model") or {})}
    prbs = data["prbs"]
    fit_on = prbs[:-1] if len(prbs) > 1 else prbs
    tools = {"ref_to_tool": {}, "ref_to_kin": {}, "kin_to_tool": {}}
    square = data["fast"][0]
    for ax in range(2):
        axn = "xy"[ax]
        for key, yk, orders in (("ref_to_tool", "z", tm), ("ref_to_kin", "zkin", km)):
            m = oe([d[yk][:, ax] for d in fit_on], [d["r"][:, ax] for d in fit_on],
                   nb=int(orders["nb"]), nf=int(orders["nf"]), nk=int(orders["nk"]), dt=1 / fs)
            rec = _pm(m)
            v = prbs[-1]
            rec["fit_validation"] = _fit_percent(v[yk][:, ax], m.simulate(v["r"][:, ax]))
            tools[key][axn] = rec
        # eq. (6) from the square-like trajectory, as in the paper (or from PRBS)
        src = str(s.get("kin_model_from", "square"))
        if src == "square":
            ys, us = square["z"][:, ax], square["zkin"][:, ax]
            other = data["fast"][1] if len(data["fast"]) > 1 else square
        elif src == "prbs":
            ys, us = [d["z"][:, ax] for d in fit_on], [d["zkin"][:, ax] for d in fit_on]
            other = prbs[-1]
        else:
            raise ValueError(f"gantry_properties.kin_model_from: 'square' or 'prbs', got {src!r}")
        m = oe(ys, us, nb=int(sq["nb"]), nf=int(sq["nf"]), nk=int(sq["nk"]), dt=1 / fs)
        rec = _pm(m)
        rec["data"] = src
        rec["fit_validation"] = _fit_percent(other["z"][:, ax], m.simulate(other["zkin"][:, ax]))
        tools["kin_to_tool"][axn] = rec
    out["tool_models"] = tools
    out.update(tune_estimators(data, out, s))
    return out


# ---------------------------------------------------------------------------------------
# estimation (controllers.estimators): eq. (23) and (25)-(28)


def tool_acceleration(acc: np.ndarray) -> np.ndarray:
    """Tool acceleration in the horizontal xy-plane from the accelerometer x/y
    channels (eq. (1): gravity has no x/y component; the tilt leak is part of
    the offset), m/s^2."""
    from controllers.estimators.accelerometer import acceleration_from_specific_force
    return acceleration_from_specific_force(acc, gravity=np.zeros(2), rotation=None)


def complementary_operators(n: int, fs: float, cutoff_hz: float):
    """Lifted operators (n, n) of the complementary estimate (23) as implemented
    (``controllers.estimators.complementary_filter``, mean removal, double
    integration, zero-phase G): from z_kin and from the acceleration to z_hat."""
    from controllers.estimators.complementary import complementary_filter
    from controllers.ilc.lifted import operator_matrix
    z0 = np.zeros(n)

    def est(zk, a):
        return complementary_filter(zk, a, fs, cutoff_hz=cutoff_hz, order=2,
                                    remove_mean=True).position
    return operator_matrix(lambda x: est(x, z0), n), operator_matrix(lambda x: est(z0, x), n)


def second_difference_matrix(n: int, fs: float) -> np.ndarray:
    """Central second difference (n, n), 1/s^2: the acceleration at the samples."""
    D = (np.diag(np.full(n - 1, 1.0), -1) - 2 * np.eye(n) + np.diag(np.full(n - 1, 1.0), 1))
    D[0, :] = D[-1, :] = 0.0            # at rest at both ends of the record
    return D * fs * fs


def estimate(case: str, m: dict, models: dict, fs: float, comp_hz) -> np.ndarray:
    """Tool-position estimate z_hat (n, 2) of case 2a (eq. (23)) or 2b (eq. (28)), m."""
    acc = tool_acceleration(m["acc"])
    if case == "2a":
        from controllers.estimators.complementary import complementary_filter
        return complementary_filter(m["zkin"], acc, fs, cutoff_hz=list(comp_hz), order=2,
                                    remove_mean=True).position
    if case == "2b":
        return kalman_estimate(m["zkin"], acc, models, fs)
    raise ValueError(f"case {case!r} uses no estimate")


def tune_estimators(data: dict, models: dict, s: dict) -> dict:
    """Estimator tuning of section 6 on the nominal 100 mm/s square and the
    estimation errors of Fig. 10 (RMS over the learning part).

    The complementary cutoffs are the paper's (eq. (24)) unless set; the
    Kalman filter's R2 is the covariance of the accelerometer residual of
    the extended model (27) on that run, and r of R1 = r I is the grid value
    with the least estimation error there ("by inspection" in the paper).
    """
    fs = data["fs"]
    comp_hz = tuple(float(v) for v in s.get("complementary_hz", PAPER["complementary_hz"]))
    sq = data["fast"][0]
    L = data["ref_fast"].path.learning
    acc = tool_acceleration(sq["acc"])
    from controllers.estimators.complementary import complementary_filter
    comp = complementary_filter(sq["zkin"], acc, fs, cutoff_hz=list(comp_hz), order=2,
                                remove_mean=True).position
    est = {"z": sq["z"], "zkin": sq["zkin"], "comp": comp}
    out = {"complementary_hz": list(comp_hz)}
    kal = tune_kalman(sq["zkin"], acc, sq["z"], models, fs, L, s)
    if kal is not None:
        out["kalman"] = kal["settings"]
        est["kalman"] = kal["estimate"]
    rms = {k: np.sqrt(np.mean((sq["z"][L] - v[L]) ** 2, axis=0)).tolist()
           for k, v in est.items() if k != "z"}
    out["estimation_rms"] = rms
    out["estimates"] = est
    return out


KALMAN_ACC_LAG = 1     # the backward second difference xa(t) is the acceleration at t - Ts


def _kalman_axis(models: dict, axis: int, fs: float, r: float, R2: float):
    import control
    from controllers.estimators.kalman import extend_with_derivatives, stationary_kalman
    b, a = _model(models, "kin_to_tool", axis)
    ext = extend_with_derivatives(control.tf(b, a, dt=1.0 / fs))
    return stationary_kalman(ext, r=r, R2=np.array([[R2]]), acc_lag=KALMAN_ACC_LAG)


def tune_kalman(zkin, acc, z, models, fs, learning, s):
    """Stationary Kalman filter of eq. (25)-(28), one per axis on the diagonal of
    model (6): R2 from the accelerometer residual of the open-loop extended
    model (27) on the nominal square, r of R1 = r I by least estimation error
    over ``kalman_r_grid`` on that run (the paper: "by inspection").

    Returns
    -------
    dict or None
        ``settings`` (r, R2 per axis: JSON-able) and ``estimate`` (n, 2), m.
    """
    import control
    from controllers.estimators.kalman import (accelerometer_residual_covariance,
                                               extend_with_derivatives)
    grid = [float(v) for v in s.get("kalman_r_grid", np.logspace(-16, -6, 21))]
    ya = acc - acc.mean(axis=0)             # at rest at both ends: the mean is the offset
    est = np.empty_like(zkin)
    settings = {"r": [], "R2": [], "acc_lag": KALMAN_ACC_LAG, "grid": grid, "rms": []}
    for ax in range(2):
        b, a = _model(models, "kin_to_tool", ax)
        ext = extend_with_derivatives(control.tf(b, a, dt=1.0 / fs))
        R2 = float(accelerometer_residual_covariance(ext, zkin[:, ax], ya[:, ax],
                                                     acc_lag=KALMAN_ACC_LAG)[0, 0])
        best = None
        rms = []
        for r in grid:
            try:
                kf = _kalman_axis(models, ax, fs, r, R2)
            except (np.linalg.LinAlgError, ValueError):
                rms.append(None)
                continue
            zh = kf.estimate(zkin[:, ax], ya[:, ax])
            e = float(np.sqrt(np.mean((z[learning, ax] - zh[learning]) ** 2)))
            rms.append(e)
            if best is None or e < best[0]:
                best = (e, r, zh)
        if best is None:
            raise ValueError(f"gantry_properties: no Kalman gain found for {'xy'[ax]} "
                             f"on the r grid {grid}")
        settings["r"].append(best[1])
        settings["R2"].append(R2)
        settings["rms"].append(rms)
        est[:, ax] = best[2]
    return {"settings": settings, "estimate": est}


def kalman_estimate(zkin, acc, models, fs):
    """Tool position from the Kalman filters tuned in the properties stage (eq. (28)), m."""
    k = models.get("kalman")
    if k is None:
        raise ValueError("gantry study: no Kalman tuning in the properties stage outputs")
    ya = acc - acc.mean(axis=0)
    return np.column_stack([_kalman_axis(models, ax, fs, k["r"][ax], k["R2"][ax])
                            .estimate(zkin[:, ax], ya[:, ax]) for ax in range(2)])


def kalman_pulse_responses(models, axis, n, fs):
    """Pulse responses (n,) of the Kalman estimate from its input z_kin and from
    the accelerometer, by running the filter on shifted unit impulses (the
    estimator is LTI from rest; the record-mean removal is left out)."""
    k = models["kalman"]
    kf = _kalman_axis(models, axis, fs, k["r"][axis], k["R2"][axis])
    t0 = 8
    imp = np.zeros(n + t0)
    imp[t0] = 1.0
    zero = np.zeros(n + t0)
    return kf.estimate(imp, zero)[t0:], kf.estimate(zero, imp)[t0:]


# ---------------------------------------------------------------------------------------
# ILC design and analysis: the Q filter of cases 2-3 and G = F_u + F_y T_uy of each case


def robust_qbar(G_w: np.ndarray, w: np.ndarray, *, gamma: float, delta: int, fs: float,
                learn_up_to_hz: float, order: int, kappa: float, numtaps: int = 801,
                guard_hz: float = 1.5):
    """Causal FIR ``Qbar`` whose forward-backward filter ``Q = Qbar^T Qbar`` learns
    up to ``learn_up_to_hz`` and stays robust where the model says ``|1 - L G| > 1``.

    Parameters
    ----------
    G_w : numpy.ndarray
        Frequency response of ``G = F_u + F_y T_uy`` on the grid w (complex).
    w : numpy.ndarray
        Uniform grid, rad/sample, from 0 to pi.
    gamma : float
        Learning gain, 1.
    delta : int
        Time shift of L, samples.
    fs : float
        Sample rate, Hz.
    learn_up_to_hz : float
        Cutoff of the low-pass part, Hz (paper: 30 Hz).
    order : int
        Butterworth order of the low-pass part.
    kappa : float
        Target bound of ``|Q| |1 - L G|`` where the model limits Q, 1 (< 1).
    numtaps : int
        Length of the linear-phase prototype (odd).
    guard_hz : float
        The model bound is applied over +-guard_hz around each frequency (a
        running minimum), so the finite FIR meets it at narrow resonances, Hz.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``(b, a)`` of Qbar (FIR: ``a = [1]``).

    Notes
    -----
    The paper (section 8.2) tunes Q "to be robust with respect to large model
    errors especially around the resonance frequencies" with learning up to
    30 Hz, without giving the filter. The rule here: target magnitude
    ``|Q| = min(|B(e^iw)|^2, kappa / |1 - L G|)`` with B the Butterworth
    low-pass; Q is realised as a zero-phase FIR (frequency sampling) and
    Qbar as its minimum-phase spectral factor (``|Qbar|^2 = |Q|``), so the
    forward-backward implementation of eq. (19) applies unchanged. If the
    realised ``sup |Q||1 - LG|`` exceeds 1, kappa is lowered and the design
    repeated.
    """
    from scipy import ndimage, signal
    b_lp, a_lp = signal.butter(order, learn_up_to_hz, fs=fs)
    B2 = np.abs(signal.freqz(b_lp, a_lp, worN=w)[1]) ** 2
    one_lg = np.abs(1.0 - gamma * np.exp(1j * w * delta) * G_w)
    limit = 1.0 / np.maximum(one_lg, 1e-12)
    bins = max(1, int(round(guard_hz / (fs / 2) * (len(w) - 1))))
    limit = ndimage.minimum_filter1d(limit, 2 * bins + 1, mode="nearest")
    k = kappa
    for _ in range(12):
        target = np.minimum(B2, k * limit)
        # linear-phase prototype with |H| = target, then the minimum-phase factor
        # with |Qbar| = sqrt(|H|) (homomorphic method)
        h = signal.firwin2(numtaps, w / np.pi, target, window="hamming")
        qbar = signal.minimum_phase(h, method="homomorphic")
        Q = np.abs(signal.freqz(qbar, [1.0], worN=w)[1]) ** 2
        if np.max(Q * one_lg) < 1.0:
            return qbar, np.array([1.0])
        k *= 0.85
    raise ValueError(f"robust_qbar: no Q with sup |Q||1 - LG| < 1 found down to kappa = {k:.3g}; "
                     f"the model G is not learnable with L = {gamma} q^{delta}")


def _ba(model: dict):
    return np.asarray(model["b"], float), np.asarray(model["a"], float)


def _model(models: dict, key: str, axis: int) -> tuple:
    try:
        return _ba(models["tool_models"][key]["xy"[axis]])
    except KeyError:
        raise ValueError(f"gantry study: identified model '{key}' ({'xy'[axis]}) missing from "
                         f"the properties stage outputs") from None


def case_lifted_G(case: str, axis: int, models: dict, n: int, fs: float, comp_hz) -> np.ndarray:
    """Lifted ``G`` (n, n) from the ILC input of one axis to the signal the ILC
    learns from, built from the identified models.

    Parameters
    ----------
    case : str
        "1", "2a", "2b" or "3".
    axis : int
        Motor (case 1) or tool axis x/y (cases 2-3), 0 or 1.
    models : dict
        Outputs of the gantry_properties stage.
    n : int
        Samples N.
    fs : float
        ILC sample rate, Hz.
    comp_hz : tuple of float
        Complementary-filter cutoffs (x, y), Hz.

    Notes
    -----
    Case 1: ``G = T_uy,i`` (motor model (3), F_u = 0, F_y = 1). Case 3:
    ``G = T_uz`` (role of model (5); u enters like the tool reference).
    Case 2A: ``G = E_kin T_u,zkin + E_acc D2 T_uz`` with E_kin, E_acc the
    lifted complementary estimator (23) as implemented (from z_kin and from the
    acceleration) and D2 the central second difference: the accelerometer sees
    the tool acceleration at the sample times. Case 2B: ``G = K_kin T_u,zkin +
    K_acc D2 T_uz`` with the Kalman filter's lifted operators from its input
    (z_kin) and from the measured acceleration (its ``acc_lag`` included).
    """
    from controllers.ilc.lifted import toeplitz_matrix
    if case == "1":
        m = models["motor_models"][axis]
        return toeplitz_matrix(_ba(m), n)
    T5 = toeplitz_matrix(_model(models, "ref_to_tool", axis), n)
    if case == "3":
        return T5
    T4 = toeplitz_matrix(_model(models, "ref_to_kin", axis), n)
    if case == "2a":
        C_kin, C_acc = complementary_operators(n, fs, comp_hz[axis])
        return C_kin @ T4 + C_acc @ second_difference_matrix(n, fs) @ T5
    if case == "2b":
        k_kin, k_acc = kalman_pulse_responses(models, axis, n, fs)
        D2 = second_difference_matrix(n, fs)
        return toeplitz_matrix(k_kin, n) @ T4 + toeplitz_matrix(k_acc, n) @ D2 @ T5
    raise ValueError(f"unknown case {case!r}")


def case_frequency_response(case: str, axis: int, models: dict, w: np.ndarray, fs: float,
                            comp_hz) -> np.ndarray:
    """Frequency response of the same ``G`` on the grid w (rad/sample), complex."""
    from scipy import signal
    if case == "1":
        return signal.freqz(*_ba(models["motor_models"][axis]), worN=w)[1]
    G5 = signal.freqz(*_model(models, "ref_to_tool", axis), worN=w)[1]
    if case == "3":
        return G5
    G4 = signal.freqz(*_model(models, "ref_to_kin", axis), worN=w)[1]
    if case == "2a":
        b, a = signal.butter(2, comp_hz[axis], fs=fs)
        C = np.abs(signal.freqz(b, a, worN=w)[1]) ** 2       # zero phase (filtfilt)
        return C * G4 + (1 - C) * G5
    if case == "2b":
        n = 4096
        k_kin, k_acc = kalman_pulse_responses(models, axis, n, fs)
        K1 = signal.freqz(k_kin, [1.0], worN=w)[1]
        K2 = signal.freqz(k_acc, [1.0], worN=w)[1]
        D2 = -4.0 * np.sin(w / 2) ** 2 * fs * fs          # central second difference
        return K1 * G4 + K2 * D2 * G5
    raise ValueError(f"unknown case {case!r}")


# ---------------------------------------------------------------------------------------
# the ILC block: one case of section 7


ILC_KEYS = {
    "case": "1 (motor angles), 2a (complementary estimate), 2b (Kalman estimate), "
            "3 (measured tool position)",
    "path": "square path settings (square_path keyword arguments), SI",
    "models_from": "stage whose outputs hold the identified models (gantry_properties)",
    "gamma": "learning gain of L = gamma q^delta, 1 (paper 0.9)",
    "delta": "time shift of L, samples (paper 5)",
    "tukey_r": "samples of each Tukey ramp of Q_w, eq. (20)-(21) (paper 100)",
    "tukey_alpha": "taper of tukeywin(2r, alpha) (paper 0.95)",
    "q_cutoff_hz": "case 1: Butterworth cutoff of Qbar, Hz (paper 10)",
    "q_order": "Butterworth order of Qbar (paper 2)",
    "learn_up_to_hz": "cases 2-3: low-pass part of the robust Q, Hz (paper 30)",
    "kappa": "cases 2-3: bound of |Q||1 - LG| where the model limits Q, 1",
    "complementary_hz": "case 2a: cutoffs of G in eq. (23), [x, y] Hz (paper 4.5, 2.625)",
    "signals": "role -> recorded signal name (q1, q2, gx, gy, ax, ay)",
    "analysis": "compute sigma-bar and rho of the lifted iteration matrix (default true)",
}


@register_block("gantry_ilc")
class GantryIlc:
    """u(k+1) = Q (u(k) + L eps(k)) on one case of seed 001, section 7.

    Settings: see :data:`ILC_KEYS`. Trial 0 must be the nominal run (no ILC):
    its errors are the nominal errors (29)-(30) of the measure (31).

    Notes
    -----
    Case 1: eps = r_y - y per motor (rad), u added to the motor-angle
    reference, du/dt to the velocity reference. Cases 2-3: eps = r - z_hat
    (or r - z) in x and y (m); u is added to the tool reference and mapped to
    the motor references by the rigid inverse kinematics (and its Jacobian for
    the velocity reference): the ILC signal still enters at the motor-angle
    reference, as in section 2.2.
    """

    settings_keys = ILC_KEYS

    def __init__(self, settings: dict, context):
        from controllers.ilc.ql import QLFilter, butterworth_ba, lead_weighting
        s = dict(settings or {})
        self.case = str(s.get("case", "")).lower()
        if self.case not in CASES:
            raise ValueError(f"gantry_ilc.case: must be one of {', '.join(CASES)}, "
                             f"got {s.get('case')!r}")
        self.ctx = context
        self.fs = context.source_rate("command")
        self.ref = make_reference(context.scenario, s.get("path"), self.fs)
        self.names = s.get("signals") or DEFAULT_SIGNALS
        self.gamma = float(s.get("gamma", PAPER["gamma"]))
        self.delta = int(s.get("delta", PAPER["delta"]))
        r = int(s.get("tukey_r", PAPER["tukey_r"]))
        alpha = float(s.get("tukey_alpha", PAPER["tukey_alpha"]))
        L = self.ref.path.learning
        n = self.ref.n
        if L.start < r or n - L.stop < r:
            raise ValueError(f"gantry_ilc.tukey_r: {r} samples do not fit in the lead-in "
                             f"({L.start}) / lead-out ({n - L.stop}) of the path")
        self.weights = lead_weighting(n, s=L.start - r, e=n - L.stop - r, r=r, alpha=alpha)
        self.learn = L
        self.models = None
        mf = s.get("models_from")
        if mf is not None:
            if mf not in context.outputs:
                raise ValueError(f"gantry_ilc.models_from: no earlier stage '{mf}' "
                                 f"(stages run so far: {', '.join(context.outputs) or 'none'})")
            self.models = context.outputs[mf]
        if self.case != "1" and self.models is None:
            raise ValueError(f"gantry_ilc: case {self.case} needs identified models: set "
                             f"models_from to the gantry_properties stage")
        self.order = int(s.get("q_order", PAPER["q_order"]))
        self.comp_hz = tuple(float(v) for v in s.get("complementary_hz", PAPER["complementary_hz"]))
        if self.case == "1":
            b, a = butterworth_ba(self.fs, float(s.get("q_cutoff_hz", PAPER["case1_cutoff_hz"])),
                                  self.order)
            qbars = [(b, a), (b, a)]
        else:
            qbars = [self._robust_q(axis, float(s.get("learn_up_to_hz", PAPER["learn_up_to_hz"])),
                                    float(s.get("kappa", 0.9))) for axis in range(2)]
        self.qbars = qbars
        self.filters = [QLFilter(self.gamma, self.delta, b, a, self.weights) for b, a in qbars]
        self.u = np.zeros((n, 2))
        self.e0_motor = self.e0_tool = None
        self.analysis = None
        if bool(s.get("analysis", True)) and self.models is not None:
            self.analysis = self._analyse()
            _log(f"gantry_ilc case {self.case}: " + ", ".join(
                f"{ax}: sigma-bar (17) = {a['sigma_bar']:.3f}, rho (16) = {a['rho']:.3f}"
                for ax, a in self.analysis.items())
                + f"  (paper: sigma-bar {PAPER['sigma'][self.case]})")
        if context.rundir is not None and self.models is not None:
            try:
                frequency_figure(self, context.rundir.plots_dir)
            except Exception as e:  # noqa: BLE001 - a figure must not stop the campaign
                _log(f"gantry_ilc: frequency figure failed: {type(e).__name__}: {e}")
        if context.rundir is not None:
            from orchestrator.rundir import write_json
            write_json(context.rundir.path / "gantry_case.json", {
                "case": self.case, "fs": self.fs, "learning": [L.start, L.stop],
                "weights_nonzero": [int(np.flatnonzero(self.weights)[0]),
                                    int(np.flatnonzero(self.weights)[-1]) + 1],
                "gamma": self.gamma, "delta": self.delta, "analysis": self.analysis,
                "qbar": [{"b": np.asarray(b).tolist(), "a": np.asarray(a).tolist()}
                         for b, a in self.qbars],
                "kinematics": {"link_length": self.ref.kin.link_length,
                               "track_y": self.ref.kin.track_y,
                               "plate_e": self.ref.kin.plate_e, "rho": self.ref.kin.rho}})

    # -- the case's G and Q ------------------------------------------------------------
    def _axes(self):
        return ("motor1", "motor2") if self.case == "1" else ("x", "y")

    def _robust_q(self, axis: int, learn_hz: float, kappa: float):
        w = np.linspace(0.0, np.pi, 2048)
        G_w = case_frequency_response(self.case, axis, self.models, w, self.fs, self.comp_hz)
        return robust_qbar(G_w, w, gamma=self.gamma, delta=self.delta, fs=self.fs,
                           learn_up_to_hz=learn_hz, order=self.order, kappa=kappa)

    def _analyse(self) -> dict:
        """sigma-bar (17) and rho (16) of the iteration matrix on the samples where
        Q_w is non-zero: "the samples of the trajectory to be fully learned plus
        twice the length of the weighting vector" (section 8.1). The ILC signal is
        zero elsewhere (Q_w = 0), so this block is the whole iteration; rho equals
        that of the full matrix (the other rows are zero)."""
        from controllers.ilc.lifted import convergence, iteration_matrix
        out = {}
        n = self.ref.n
        nz = np.flatnonzero(self.weights)
        win = slice(int(nz[0]), int(nz[-1]) + 1)
        for i, ax in enumerate(self._axes()):
            G = case_lifted_G(self.case, i, self.models, n, self.fs, self.comp_hz)
            Q, L = self.filters[i].matrices()
            M = iteration_matrix(Q, L, Tuy=G, Fu=0.0, Fy=1.0)[win, win]
            c = convergence(M)
            out[ax] = {"sigma_bar": c.max_singular_value, "rho": c.spectral_radius, "n": c.n}
        return out

    # -- after every trial ---------------------------------------------------------------
    def update(self, result, state) -> BlockOutput:
        from controllers.ilc.metric import relative_norm_percent
        ref, n, L = self.ref, self.ref.n, self.learn
        m = measured(result, n, ref.kin, self.names)
        e_motor = ref.ry - m["q"]
        e_tool = ref.r - m["z"]
        if self.e0_motor is None:
            if state.trial != 0 or np.any(self.u):
                raise ValueError("gantry_ilc: the nominal errors (29)-(30) come from trial 0, "
                                 "which must run without ILC")
            self.e0_motor, self.e0_tool = e_motor.copy(), e_tool.copy()
        mot = relative_norm_percent(e_motor[L], self.e0_motor[L])
        tool = relative_norm_percent(e_tool[L], self.e0_tool[L])
        zhat = None
        if self.case == "1":
            eps = e_motor
        elif self.case == "3":
            eps = e_tool
        else:
            zhat = estimate(self.case, m, self.models, self.fs, self.comp_hz)
            eps = ref.r - zhat
        self.u = np.column_stack([f.update(self.u[:, i], eps[:, i])
                                  for i, f in enumerate(self.filters)])
        if self.case == "1":
            q, qd = motor_command(ref, self.u, self.fs)
        else:
            q, qd = tool_command(ref, self.u, self.fs)
        table = command_table(self.ctx.system, q, qd)
        full = result.tables["command"].copy()
        full[:n] = table
        full[n:] = table[-1]
        info = {"motor_1": float(mot[0]), "motor_2": float(mot[1]),
                "tool_x": float(tool[0]), "tool_y": float(tool[1]), "case": self.case}
        if self.analysis is not None:
            info["sigma_bar"] = {k: v["sigma_bar"] for k, v in self.analysis.items()}
            info["rho"] = {k: v["rho"] for k, v in self.analysis.items()}
        # the next ILC signal is in the block state (trial file /block_state/0/u)
        return BlockOutput(tables={"command": full}, metric=float(np.mean(tool)), info=info)

    def get_state(self) -> dict:
        st = {"u": self.u}
        if self.e0_motor is not None:
            st.update(e0_motor=self.e0_motor, e0_tool=self.e0_tool)
        return st

    def set_state(self, st: dict) -> None:
        self.u = np.asarray(st["u"], float)
        if "e0_motor" in st:
            self.e0_motor = np.asarray(st["e0_motor"], float)
            self.e0_tool = np.asarray(st["e0_tool"], float)


# ---------------------------------------------------------------------------------------
# stage: the robot's properties and models (sections 3-4, 6)


def _stage_summary(ctx, wall: float) -> None:
    """summary.json of a procedure stage with its own wall time, s (the study adds
    the contract keys it lacks)."""
    ctx.rundir.write_summary({"scenario": ctx.scenario.name, "trials": [], "best_trial": None,
                              "stopped_because": "max-trials", "wall_time_s": wall})


@register_stage("gantry_properties")
def properties_stage(ctx) -> dict:
    """Experiments and models of sections 3-4 and 6; writes figures into plots/.

    Returns the models for the ILC blocks and ``tables = {"command": nominal}``.
    """
    s = dict(ctx.settings or {})
    bad = sorted(set(s) - set(PROPERTY_KEYS))
    if bad:
        raise ValueError(f"gantry_properties: unknown setting(s) {bad}; valid: "
                         f"{', '.join(sorted(PROPERTY_KEYS))}")
    t0 = time.monotonic()
    data = run_experiments(ctx, s)
    t_exp = time.monotonic() - t0
    out = identify(data, s)
    out["resonances"] = impulse_resonances(ctx.scenario)
    ref = data["ref_fast"]
    sys_ = ctx.build_system()
    try:
        out["tables"] = {"command": command_table(sys_, ref.ry, ref.ryd)}
    finally:
        sys_.close()
    out["experiments_wall_s"] = t_exp
    out["wall_s"] = time.monotonic() - t0
    _save_property_data(ctx.rundir.path, data, out)
    try:
        property_figures(ctx.rundir.path, data, out)
    except Exception as e:  # noqa: BLE001 - figures must not lose the models
        _log(f"gantry_properties: figures failed: {type(e).__name__}: {e}")
    out.pop("estimates", None)           # signals: in properties_data.npz
    _stage_summary(ctx, out["wall_s"])
    return out


def _save_property_data(path: Path, data: dict, out: dict) -> None:
    """The experiment signals as ``properties_data.npz`` (SI, opens with numpy alone)."""
    arrays = {"fs": np.array(data["fs"])}
    for key in ("ref_fast", "ref_slow"):
        ref = data[key]
        arrays[f"{key}/r"] = ref.r
        arrays[f"{key}/ry"] = ref.ry
        arrays[f"{key}/learning"] = np.array([ref.path.learning.start, ref.path.learning.stop])
    for j, d in enumerate(data["fast"]):
        for k in ("q", "zkin", "z", "acc"):
            arrays[f"fast{j}/{k}"] = d[k]
    for k in ("q", "zkin", "z", "acc"):
        arrays[f"slow/{k}"] = data["slow"][k]
    for j, d in enumerate(data["steps"]):
        arrays[f"step{j}/q_cmd"] = d["q_cmd"]
        arrays[f"step{j}/q"] = d["q"]
    for j, d in enumerate(data["prbs"]):
        for k in ("r", "z", "zkin", "q_cmd", "q"):
            arrays[f"prbs{j}/{k}"] = d[k]
    for k, v in (out.get("estimates") or {}).items():
        arrays[f"estimates/{k}"] = np.asarray(v)
    np.savez_compressed(path / "properties_data.npz", **arrays)


@register_stage("gantry_repeat")
def repeat_stage(ctx) -> dict:
    """Fig. 17-18: the case-1 ILC repeated from identical first-iteration inputs.

    Settings: ``repeats`` (5), ``iterations`` (5), ``block`` (the gantry_ilc
    settings, default case 1 of the paper). Each repeat runs the nominal command
    and then ILC iterations; the non-repeatable effects differ between repeats
    (the mechanism's trial index is ``100 * repeat + iteration``).
    """
    from orchestrator.campaign import BlockContext, CampaignState
    t0 = time.monotonic()
    s = dict(ctx.settings or {})
    bad = sorted(set(s) - {"repeats", "iterations", "block"})
    if bad:
        raise ValueError(f"gantry_repeat: unknown setting(s) {bad}; valid: block, iterations, "
                         f"repeats")
    reps, iters = int(s.get("repeats", 5)), int(s.get("iterations", 5))
    settings = dict(s.get("block") or {"case": "1"})
    settings.setdefault("analysis", False)
    motor = np.zeros((reps, iters + 1, 2))
    tool = np.zeros((reps, iters + 1, 2))
    system = ctx.build_system()
    try:
        for rep in range(reps):
            blk = GantryIlc(settings, BlockContext(ctx.scenario, system, ctx.outputs, None))
            ref = blk.ref
            tables = {"command": command_table(system, ref.ry, ref.ryd)}
            metrics = []
            for k in range(iters + 1):
                res = ctx.run_trial(system, 100 * rep + k, tables)
                if res.status != "ok":
                    raise RuntimeError(f"repeat {rep}, iteration {k} failed: {res.error}")
                out = blk.update(res, CampaignState(k, metrics, res.tables))
                metrics.append(out.metric)
                motor[rep, k] = out.info["motor_1"], out.info["motor_2"]
                tool[rep, k] = out.info["tool_x"], out.info["tool_y"]
                tables = out.tables
    finally:
        system.close()
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6))
    it = np.arange(iters + 1)
    for ax, data, labels, title in ((axs[0], motor, ("motor 1", "motor 2"), "motor side"),
                                    (axs[1], tool, ("x", "y"), "tool side")):
        for i in range(2):
            lo, hi = data[:, :, i].min(axis=0), data[:, :, i].max(axis=0)
            ax.fill_between(it, lo, hi, alpha=0.3)
            ax.plot(it, data[:, :, i].mean(axis=0), "o-", ms=3, label=labels[i])
        ax.set_yscale("log")
        ax.set_xlabel("iteration")
        ax.set_ylabel("eq. (31) [% of nominal]")
        ax.set_title(f"{title}: spread over {reps} repeats", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 17 / 18 analogue: case 1 repeated from identical first inputs",
                 fontsize=10)
    fig.tight_layout()
    ctx.rundir.plots_dir.mkdir(parents=True, exist_ok=True)
    fig.savefig(ctx.rundir.plots_dir / "fig17_18_repeat.png", dpi=120)
    plt.close(fig)
    _stage_summary(ctx, time.monotonic() - t0)
    return {"motor": motor, "tool": tool,
            "spread_motor": (motor.max(axis=0) - motor.min(axis=0)).tolist(),
            "spread_tool": (tool.max(axis=0) - tool.min(axis=0)).tolist()}


# ---------------------------------------------------------------------------------------
# figures


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _tool_path(ax, r, curves, title):
    ax.plot(1e3 * r[:, 0], 1e3 * r[:, 1], "k--", lw=1, label="reference")
    for label, z, style in curves:
        ax.plot(1e3 * z[:, 0], 1e3 * z[:, 1], style, lw=1, label=label)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)


def property_figures(path: Path, data: dict, out: dict) -> list[Path]:
    """Fig. 4, 7, 8, 9 and 10 analogues into ``path/plots``."""
    plt = _plt()
    plots = Path(path) / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    files = []
    fs = data["fs"]
    rho = data["ref_fast"].kin.rho

    fig, axs = plt.subplots(1, 2, figsize=(9, 4.2))
    for ax, key, dkey, title in ((axs[0], "ref_slow", "slow", "v = 10 mm/s"),
                                 (axs[1], "ref_fast", "fast", "v = 100 mm/s")):
        d = data[dkey] if dkey == "slow" else data[dkey][0]
        _tool_path(ax, data[key].r, [("measured (gauges)", d["z"], "b-")], title)
    fig.suptitle("Fig. 4 analogue: nominal performance (no ILC)", fontsize=10)
    fig.tight_layout()
    files.append(plots / "fig04_nominal.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)

    if len(data["fast"]) > 1:
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        q1 = data["fast"][0]["q"]
        t = np.arange(len(q1)) / fs
        for i, ax in enumerate(axs):
            for j, d in enumerate(data["fast"][1:], start=2):
                ax.plot(t, 1e3 * rho * (q1[:, i] - d["q"][:, i]), lw=0.8, label=f"j = {j}")
            ax.set_ylabel(f"cart {i + 1} [mm]")
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7, ncol=4)
        axs[-1].set_xlabel("time [s]")
        fig.suptitle("Fig. 7 analogue: repeatability, eq. (2): (q_1 - q_j) / eta, tool side",
                     fontsize=10)
        fig.tight_layout()
        files.append(plots / "fig07_repeatability.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)

    mm = out.get("motor_models")
    if mm and data["steps"]:
        from scipy import signal
        d = data["steps"][len(data["steps"]) // 2]
        t = np.arange(len(d["q"])) / fs
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for i, ax in enumerate(axs):
            m = mm[i]
            y = signal.lfilter(m["b"], m["a"], d["q_cmd"][:, i])
            ax.plot(t, 1e3 * rho * d["q_cmd"][:, i], "k--", lw=1, label="reference")
            ax.plot(t, 1e3 * rho * d["q"][:, i], "b-", lw=1, label="measured")
            ax.plot(t, 1e3 * rho * y, "r:", lw=1.5, label="model (3)")
            ax.set_ylabel(f"motor {i + 1} [mm]")
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7)
        axs[-1].set_xlabel("time [s]")
        fig.suptitle(f"Fig. 8 analogue: motor models, {1e3 * d['amplitude']:g} mm step "
                     f"(divided by the gear ratio)", fontsize=10)
        fig.tight_layout()
        files.append(plots / "fig08_motor_models.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)

    tm = out.get("tool_models")
    if tm:
        from scipy import signal
        fig, axs = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
        w = np.linspace(1e-3, np.pi, 2048)
        f = w * fs / (2 * np.pi)
        for j, ax_name in enumerate(("x", "y")):
            for key, style, label in (("ref_to_tool", "b-", "r -> z (role of (5))"),
                                      ("kin_to_tool", "r--", "z_kin -> z (role of (6))"),
                                      ("ref_to_kin", "g:", "r -> z_kin (role of (4))")):
                m = tm[key][ax_name]
                _, H = signal.freqz(m["b"], m["a"], worN=w)
                axs[0, j].semilogx(f, 20 * np.log10(np.abs(H) + 1e-12), style, lw=1, label=label)
                axs[1, j].semilogx(f, np.unwrap(np.angle(H)) * 180 / np.pi, style, lw=1)
            axs[0, j].set_title(f"{ax_name}-direction", fontsize=9)
            axs[0, j].set_ylabel("magnitude [dB]")
            axs[1, j].set_ylabel("phase [deg]")
            axs[1, j].set_xlabel("frequency [Hz]")
            for a in axs[:, j]:
                a.grid(alpha=0.3, which="both")
        axs[0, 0].legend(fontsize=7)
        fig.suptitle("Fig. 9 analogue: identified black-box models (diagonal elements)",
                     fontsize=10)
        fig.tight_layout()
        files.append(plots / "fig09_models.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)

    est = out.get("estimates")
    if est:
        z = np.asarray(est["z"])
        t = np.arange(len(z)) / fs
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for i, ax in enumerate(axs):
            for key, style, label in (("zkin", "g-", "kinematics"), ("comp", "b-", "comp. filter"),
                                      ("kalman", "r-", "Kalman")):
                if key in est:
                    ax.plot(t, 1e6 * (z[:, i] - np.asarray(est[key])[:, i]), style, lw=0.8,
                            label=label)
            ax.set_ylabel(f"{'xy'[i]} error [um]")
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7, ncol=3)
        axs[-1].set_xlabel("time [s]")
        fig.suptitle("Fig. 10 analogue: estimation error z - z_hat, nominal 100 mm/s square",
                     fontsize=10)
        fig.tight_layout()
        files.append(plots / "fig10_estimation.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)
    return files


def frequency_figure(blk, plots: Path) -> Path:
    """Fig. 19 / 23 analogue: ``|1 - L G|`` from the identified models against
    ``|Q|^-1 = |Qbar|^-2`` per axis; monotone convergence for long records needs
    the first below the second (``|Q| |1 - L G| < 1``)."""
    from scipy import signal
    plt = _plt()
    w = np.linspace(1e-3, np.pi, 2048)
    f = w * blk.fs / (2 * np.pi)
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for i, ax_name in enumerate(blk._axes()):
        G_w = case_frequency_response(blk.case, i, blk.models, w, blk.fs, blk.comp_hz)
        one_lg = np.abs(1 - blk.gamma * np.exp(1j * w * blk.delta) * G_w)
        Q = np.abs(signal.freqz(*blk.qbars[i], worN=w)[1]) ** 2
        ax = axs[i]
        ax.semilogy(f, one_lg, "b-", lw=1, label="|1 - L G|")
        ax.semilogy(f, 1.0 / np.maximum(Q, 1e-12), "r--", lw=1, label="|Q|^-1 = |Qbar|^-2")
        ax.semilogy(f, Q * one_lg, "k:", lw=1, label="|Q| |1 - L G|")
        ax.axhline(1.0, color="0.5", lw=0.5)
        ax.set_ylim(1e-2, 1e2)
        ax.set_xlabel("frequency [Hz]")
        ax.set_title(ax_name, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    axs[0].legend(fontsize=7)
    fig.suptitle(f"{CASE_TITLE[blk.case]}: frequency-domain convergence picture "
                 f"(Fig. 19 / 23 analogue)", fontsize=10)
    fig.tight_layout()
    plots.mkdir(parents=True, exist_ok=True)
    out = plots / f"case{blk.case}_frequency.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def read_case(run_dir) -> dict:
    """One case's run directory as arrays: per-trial measures (31), its settings,
    and the nominal (trial 0) and last trial's signals."""
    from orchestrator.rundir import RunDir
    rd = RunDir(run_dir)
    summary = rd.summary() or {}
    meta = json.loads((rd.path / "gantry_case.json").read_text())
    trials = [t for t in summary.get("trials", []) if t.get("motor_1") is not None]
    kin_p = meta["kinematics"]
    from plants.gantry_tau.kinematics import Kinematics
    kin = Kinematics(**kin_p)
    out = {"meta": meta, "summary": summary, "kin": kin,
           "motor": np.array([[t["motor_1"], t["motor_2"]] for t in trials]),
           "tool": np.array([[t["tool_x"], t["tool_y"]] for t in trials])}
    done = rd.finished_trials()
    if done:
        first, last = rd.read_trial(done[0])["result"], rd.read_trial(done[-1])["result"]
        cmd0 = first.tables["command"]
        n = len(first.signals["gantry.q1"])
        out["ry"] = cmd0[:n, :2]
        out["r"] = np.column_stack(kin.forward(cmd0[:n, 0], cmd0[:n, 1]))
        for key, res in (("first", first), ("last", last)):
            q = np.column_stack([res.signals["gantry.q1"], res.signals["gantry.q2"]])
            out[key] = {"q": q, "zkin": np.column_stack(kin.forward(q[:, 0], q[:, 1])),
                        "z": np.column_stack([res.signals["gantry.gauge_x"],
                                              res.signals["gantry.gauge_y"]]),
                        "index": res.index}
    return out


@register_figure("gantry_case")
def case_figures(run_dir, summary, out_dir) -> list:
    """Measure (31) per iteration (Fig. 12, 16) and the tool path of the last
    iteration (Fig. 15, 20, 24) of one case."""
    plt = _plt()
    c = read_case(run_dir)
    case = c["meta"]["case"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6))
    it = np.arange(len(c["motor"]))
    for i in range(2):
        axs[0].plot(it, c["motor"][:, i], "o-", ms=3, label=f"motor {i + 1}")
        axs[1].plot(it, c["tool"][:, i], "o-", ms=3, label="xy"[i])
    axs[0].set_title("motor side, eq. (31)", fontsize=9)
    axs[1].set_title("tool side, eq. (31)", fontsize=9)
    for ax in axs:
        ax.set_xlabel("iteration")
        ax.set_ylabel("% of nominal")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.suptitle(f"{CASE_TITLE[case]}: Fig. 12 / 16 analogue", fontsize=10)
    fig.tight_layout()
    files.append(out_dir / f"case{case}_measure31.png")
    fig.savefig(files[-1], dpi=120)
    plt.close(fig)
    if "last" in c:
        L = slice(*c["meta"]["learning"])
        fig, axs = plt.subplots(1, 2, figsize=(9, 4.2))
        for ax, key, title in ((axs[0], "first", "iteration 0 (nominal)"),
                               (axs[1], "last", f"after {c['last']['index']} iterations")):
            d = c[key]
            _tool_path(ax, c["r"][L], [("kinematics", d["zkin"][L], "g-"),
                                       ("measured", d["z"][L], "b-")], title)
        fig.suptitle(f"{CASE_TITLE[case]}: tool performance on the learning part "
                     f"(Fig. 15 / 20 / 24 analogue)", fontsize=10)
        fig.tight_layout()
        files.append(out_dir / f"case{case}_toolpath.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)
        # Fig. 13 / 14: errors over time, nominal vs last iteration
        fs = float(c["meta"]["fs"])
        rho = c["kin"].rho
        t = np.arange(len(c["r"])) / fs
        fig, axs = plt.subplots(2, 2, figsize=(10, 5), sharex=True)
        for i in range(2):
            for key, style, label in (("first", "k-", "nominal (29)/(30)"),
                                      ("last", "r-", f"iteration {c['last']['index']}")):
                d = c[key]
                axs[0, i].plot(t, 1e3 * rho * (c["ry"][:, i] - d["q"][:, i]), style, lw=0.8,
                               label=label)
                axs[1, i].plot(t, 1e3 * (c["r"][:, i] - d["z"][:, i]), style, lw=0.8)
            axs[0, i].set_title(f"motor {i + 1} (divided by the gear ratio)", fontsize=9)
            axs[1, i].set_title(f"tool {'xy'[i]}", fontsize=9)
            for a in axs[:, i]:
                a.axvspan(t[L.start], t[L.stop - 1], color="0.9", zorder=0)
                a.set_ylabel("error [mm]")
                a.grid(alpha=0.3)
            axs[1, i].set_xlabel("time [s]")
        axs[0, 0].legend(fontsize=7)
        fig.suptitle(f"{CASE_TITLE[case]}: errors over time, learning part shaded "
                     f"(Fig. 13 / 14 analogue)", fontsize=10)
        fig.tight_layout()
        files.append(out_dir / f"case{case}_errors.png")
        fig.savefig(files[-1], dpi=120)
        plt.close(fig)
    return files


# ---------------------------------------------------------------------------------------
# stage: the study report


REPORT_KEYS = {"cases": "case -> stage name of its campaign (default case1, case2a, ...)",
               "properties": "stage name of gantry_properties (default properties)",
               "repeat": "stage name of gantry_repeat (default repeat; optional)",
               "table_iterations": "[first, last] iterations averaged for Table 1 (paper 5, 10)"}


def table1(cases: dict, first: int = 5, last: int = 10) -> dict:
    """Mean of the tool-side measure (31) over iterations first..last per case and axis, %.

    Parameters
    ----------
    cases : dict
        Case -> ``{"tool": (n_trials, 2) array}`` of measure (31), %, trial 0 nominal.
    first, last : int
        Iterations averaged (Table 1 of the paper: 5 to 10).

    Examples
    --------
    >>> tool = np.column_stack([np.linspace(100, 10, 11), np.full(11, 20.0)])
    >>> table1({"1": {"tool": tool}})["1"]["x"]       # mean of 55, 46, ..., 10
    32.5
    """
    out = {}
    for case, c in cases.items():
        tool = c["tool"]
        if len(tool) <= first:
            continue
        sel = tool[first:last + 1]
        out[case] = {"x": float(sel[:, 0].mean()), "y": float(sel[:, 1].mean()),
                     "iterations": [first, min(last, len(tool) - 1)]}
    return out


@register_stage("gantry_report")
def report_stage(ctx) -> dict:
    """Table 1 analogue, Fig. 22, the per-case figures and ``report.md``."""
    s = dict(ctx.settings or {})
    bad = sorted(set(s) - set(REPORT_KEYS))
    if bad:
        raise ValueError(f"gantry_report: unknown setting(s) {bad}; valid: "
                         f"{', '.join(sorted(REPORT_KEYS))}")
    root = ctx.rundir.path.parent
    stages = s.get("cases") or {c: f"case{c}" for c in CASES}
    cases = {}
    for case, stage in stages.items():
        if (root / stage / "gantry_case.json").is_file():
            cases[str(case)] = read_case(root / stage)
    if not cases:
        raise ValueError(f"gantry_report: no case run directory found under {root} "
                         f"(looked for {', '.join(stages.values())})")
    first, last = s.get("table_iterations", [5, 10])
    tab = table1(cases, int(first), int(last))
    plots = ctx.rundir.plots_dir
    plots.mkdir(parents=True, exist_ok=True)
    figs = {}
    for case, stage in stages.items():
        if str(case) in cases:
            figs[str(case)] = case_figures(root / stage, None, plots) + sorted(
                (root / stage / "plots").glob("case*_frequency.png"))
    figs["fig22"] = _fig22(cases, plots)
    rep_plots = sorted((root / s.get("repeat", "repeat") / "plots").glob("fig*.png"))
    prop_stage = s.get("properties", "properties")
    props = ctx.outputs.get(prop_stage, {})
    prop_plots = sorted((root / prop_stage / "plots").glob("fig*.png"))
    walls = {}
    for st in ctx.scenario.stages or []:          # in study order
        p = root / st.name / "summary.json"
        if st.name != ctx.stage.name and p.is_file():
            walls[st.name] = float(json.loads(p.read_text()).get("wall_time_s") or 0.0)
    analysis = {c: v["meta"].get("analysis") for c, v in cases.items()}
    text = _report_md(cases, tab, analysis, props, prop_plots + rep_plots, figs, walls,
                      ctx.rundir.path)
    (ctx.rundir.path / "report.md").write_text(text)
    summary = {"scenario": ctx.scenario.name, "trials": [], "best_trial": None,
               "stopped_because": "max-trials", "table1": tab,
               "table1_paper": {c: {"x": v[0], "y": v[1]} for c, v in PAPER["table1"].items()},
               "lifted": analysis, "stage_wall_time_s": walls,
               "wall_time_s": float(sum(walls.values()))}
    ctx.rundir.write_summary(summary)
    return {"table1": tab}


def _fig22(cases: dict, plots: Path) -> list:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    for case, c in cases.items():
        it = np.arange(len(c["tool"]))
        for i in range(2):
            axs[i].plot(it, c["tool"][:, i], "o-", ms=3, label=CASE_TITLE[case])
    for i, ax in enumerate(axs):
        ax.set_title(f"tool side, {'xy'[i]}-direction", fontsize=9)
        ax.set_xlabel("iteration")
        ax.set_ylabel("eq. (31) [% of nominal]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axs[1].legend(fontsize=7)
    fig.suptitle("Fig. 22 analogue: tool-side error measure (31) for the cases", fontsize=10)
    fig.tight_layout()
    out = plots / "fig22_cases.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return [out]


def _rel(p: Path, base: Path) -> str:
    try:
        return str(Path(p).relative_to(base))
    except ValueError:
        import os
        return os.path.relpath(p, base)


def _fmt(v, nd=1):
    return "-" if v is None else f"{v:.{nd}f}"


def _report_md(cases, tab, analysis, props, prop_plots, figs, walls, base: Path) -> str:
    L = []
    add = L.append
    add("# Gantry-Tau ILC study (seed 001), simulated\n")
    add("Planar pymunk Gantry-Tau (`plants/gantry_tau`, 1 kHz) under two CascadePPI FMUs "
        "(250 Hz), the 100 mm/s square of section 3.1 with lead-in / learning part / "
        "lead-out, Q/L ILC of eq. (8)-(10), (18)-(22) with L = 0.9 q^5 and Tukey weighting "
        "(r = 100). Numbers below are computed by this run; the paper's are beside them. "
        "Nothing was tuned to reach the paper's numbers; the choices are in "
        "`plants/gantry_tau/README.md` and `orchestrator/studies/gantry.py`.\n")
    total = sum(walls.values())
    add(f"Wall time of the stages: {', '.join(f'{k} {v:.1f} s' for k, v in walls.items())}; "
        f"total {total:.1f} s.\n")

    add("## Robot properties (sections 3-4)\n")
    res = props.get("resonances")
    if res:
        add(f"Impulse test on the tool plate, braked motors: {res['x']:.2f} Hz in x, "
            f"{res['y']:.2f} Hz in y (paper: 7.4 Hz, 11.4-11.5 Hz).\n")
    mm = props.get("motor_models")
    if mm:
        add("Motor models from 1, 1.5 and 2 mm steps, all motors moving (ARX na = nb = 1), "
            "eq. (3):\n")
        add("| motor | nk | b | a (pole) | static gain | paper |")
        add("|---|---|---|---|---|---|")
        paper3 = [(0.03527, 0.9647), (0.03425, 0.9656), (0.02748, 0.9728)]
        for i, m in enumerate(mm):
            b = float(np.sum(m["b"]))
            pole = -float(m["a"][1]) if len(m["a"]) > 1 else 0.0
            pb, pa = paper3[i]
            add(f"| {i + 1} | {m['nk']} | {b:.5f} | {pole:.4f} | {b / (1 - pole):.3f} | "
                f"q^-5 {pb}/(1 - {pa} q^-1) |")
        add("")
    est = props.get("estimation_rms")
    if est:
        add("Estimation error on the nominal square (RMS over the learning part, um), "
            "Fig. 10:\n")
        add("| estimate | x | y |")
        add("|---|---|---|")
        for k, label in (("zkin", "kinematics z_kin"), ("comp", "complementary (23)"),
                         ("kalman", "Kalman (28)")):
            if k in est:
                add(f"| {label} | {1e6 * est[k][0]:.1f} | {1e6 * est[k][1]:.1f} |")
        add("")
    for p in prop_plots:
        add(f"![{p.stem}]({_rel(p, base)})\n")

    add("## Convergence analysis: lifted iteration matrix, eq. (16)-(17)\n")
    add("| case | axis | sigma-bar (17) | rho (16) | paper sigma-bar |")
    add("|---|---|---|---|---|")
    for case in CASES:
        a = analysis.get(case)
        if not a:
            continue
        for ax, v in a.items():
            add(f"| {case} | {ax} | {v['sigma_bar']:.3f} | {v['rho']:.3f} | "
                f"{PAPER['sigma'][case]} |")
    add("")

    add("## Table 1 analogue: tool-side measure (31), mean of iterations 5-10\n")
    add("| | " + " | ".join(CASE_TITLE[c] for c in CASES if c in tab) + " |")
    add("|---|" + "---|" * sum(c in tab for c in CASES))
    for j, ax in enumerate(("x", "y")):
        cells = []
        for c in CASES:
            if c in tab:
                cells.append(f"{tab[c][ax]:.1f} % (paper {PAPER['table1'][c][j]} %)")
        add(f"| {ax} | " + " | ".join(cells) + " |")
    add("")
    c1 = cases.get("1")
    if c1 is not None:
        mot = c1["motor"]
        k5 = min(5, len(mot) - 1)
        add(f"Case 1, motor side (Fig. 12): after {k5} iterations "
            f"{_fmt(mot[k5, 0])} % / {_fmt(mot[k5, 1])} % (motors 1/2), after "
            f"{len(mot) - 1}: {_fmt(mot[-1, 0])} % / {_fmt(mot[-1, 1])} % "
            f"(paper: about 2 % after five iterations).\n")
    add(_agreement(cases, tab))
    add(_explanations(cases, props, base.parent))
    for key in ["fig22"] + [c for c in CASES if c in figs]:
        for p in figs.get(key, []):
            add(f"![{Path(p).stem}]({_rel(p, base)})\n")
    return "\n".join(L) + "\n"


def _explanations(cases, props, root: Path) -> str:
    """Measured reasons for the differences: how much of the nominal tool error the
    motor side cannot see, the non-repeatable part, and what the Kalman filter uses."""
    out = ["## Why the numbers differ from the paper (measured on this run)\n"]
    c1 = cases.get("1")
    mm = props.get("motor_models") or []
    pole_text = (", identified pole " + " / ".join(f"{m['pole']:.4f}" for m in mm)) if mm else ""
    if c1 is not None and "first" in c1:
        L = slice(*c1["meta"]["learning"])
        d = c1["first"]
        e_tool = np.linalg.norm(c1["r"][L] - d["z"][L], axis=0)
        e_defl = np.linalg.norm(d["zkin"][L] - d["z"][L], axis=0)
        share = 100 * e_defl / e_tool
        out.append(
            f"* The part of the nominal tool error that the motor side cannot see, "
            f"|z - z_kin| / |r - z| on the learning part, is {share[0]:.1f} % in x and "
            f"{share[1]:.1f} % in y. With the motor error learned away this is roughly the "
            f"floor of case 1 on the tool side. In the simulation the nominal error is mostly "
            f"motor lag (the slow cascade loop{pole_text} and its delay), which ILC removes "
            f"in both directions; the deflection of the 11.5 Hz y-mode is a smaller share. "
            f"On the real robot the y share was larger (the paper's case 1 leaves 36.1 % in "
            f"y): this two-mode model has no kinematic errors (140 um on the prototype), no "
            f"x-y cross-coupling and no modes besides the two designed ones.")
        e_mot = c1["ry"][L] - d["q"][L]
        spec = np.abs(np.fft.rfft(e_mot - e_mot.mean(axis=0), axis=0)) ** 2
        f = np.fft.rfftfreq(len(e_mot), 1.0 / float(c1["meta"]["fs"]))
        hi = 100 * np.sqrt(spec[f > 10.0].sum(axis=0) / spec.sum(axis=0))
        out.append(
            f"* The case-1 Q filter (10 Hz Butterworth, forward-backward) does not learn above "
            f"10 Hz: {hi[0]:.1f} % / {hi[1]:.1f} % of the nominal motor error norm (motors "
            f"1 / 2) lies there, part of the motor-side floor of case 1.")
    npz = root / "properties" / "properties_data.npz"
    if npz.is_file():
        with np.load(npz) as f:
            ks = sorted(k for k in f.files if k.startswith("fast") and k.endswith("/q"))
            if len(ks) > 1:
                lo, hi = f["ref_fast/learning"]
                ry = f["ref_fast/ry"]
                q1 = f[ks[0]]
                diffs = [np.sqrt(np.mean((q1[lo:hi] - f[k][lo:hi]) ** 2)) for k in ks[1:]]
                nom = np.sqrt(np.mean((ry[lo:hi] - q1[lo:hi]) ** 2))
                out.append(
                    f"* Non-repeatable part (Fig. 7): identical runs differ by "
                    f"{100 * np.mean(diffs) / nom:.1f} % of the nominal motor error (RMS, "
                    f"learning part), from the trial-to-trial friction (5 % spread, stiction) "
                    f"and sensor noise; ILC cannot remove it, which bounds the motor-side "
                    f"measure (31) from below (paper: about 2 %).")
    kal = props.get("kalman")
    est = props.get("estimation_rms")
    if kal and est:
        at_min = all(r <= min(kal["grid"]) * 1.0001 for r in kal["r"])
        out.append(
            f"* Estimation (Fig. 10): RMS error kinematics {1e6 * est['zkin'][0]:.0f} / "
            f"{1e6 * est['zkin'][1]:.0f} um, complementary {1e6 * est['comp'][0]:.0f} / "
            f"{1e6 * est['comp'][1]:.0f} um, Kalman {1e6 * est['kalman'][0]:.1f} / "
            f"{1e6 * est['kalman'][1]:.1f} um (x / y). "
            + ("The chosen process noise r is the smallest of the grid for both axes: the "
               "filter trusts model (6) and hardly uses the accelerometer. The simulated "
               "tool motion is a linear function of the motor motion (the structure is "
               "driven only through the carts), so a model identified on one run predicts "
               "it on the next to a micrometre; the real robot's model (6) was far from "
               "that, so its Kalman filter was only slightly better than complementary "
               "filtering. This is why case 2B lands on case 3 here."
               if at_min else
               "The filter uses both model (6) and the accelerometer (r inside the grid)."))
    out.append("")
    return "\n".join(out)


def _agreement(cases, tab) -> str:
    """Plain statements: where the simulation agrees with the paper's findings and where not."""
    out = ["## Paper's findings against this simulation\n"]

    def say(ok, text):
        out.append(f"* {'agrees' if ok else 'DISAGREES'}: {text}")
    c1 = cases.get("1")
    if c1 is not None:
        mot = c1["motor"]
        final = mot[-1].max()
        k = int(np.argmax(np.all(mot <= 1.25 * mot[-1] + 0.5, axis=1)))
        say(final < 10 and k <= 6,
            f"case 1 brings the motor-side error to a few per cent ({final:.1f} % after "
            f"{len(mot) - 1} iterations, within 25 % of that level from iteration {k}).")
        if "1" in tab:
            t1 = tab["1"]
            m_mean = float(mot[5:].mean()) if len(mot) > 5 else float(mot[-1].mean())
            say(min(t1["x"], t1["y"]) > m_mean,
                f"the tool side improves less than the motor side in case 1 (tool x "
                f"{t1['x']:.1f} %, y {t1['y']:.1f} % against motor {m_mean:.1f} %).")
            say(t1["y"] > t1["x"],
                f"in case 1 y is the weaker direction (y {t1['y']:.1f} % vs x {t1['x']:.1f} %; "
                f"paper 36.1 % vs 13.3 %).")
    for c in ("2a", "2b"):
        if c in tab and "1" in tab:
            say(tab[c]["y"] < tab["1"]["y"],
                f"case {c.upper()} improves y over case 1 ({tab[c]['y']:.1f} % vs "
                f"{tab['1']['y']:.1f} %; paper {PAPER['table1'][c][1]} % vs 36.1 %).")
    if "3" in tab:
        others = [tab[c] for c in ("2a", "2b") if c in tab]
        if others:
            best = min(min(o["x"], o["y"]) for o in others)
            ok = all(tab["3"][ax] <= min(o[ax] for o in others) * 1.05 for ax in ("x", "y"))
            say(ok, f"case 3 does at least as well as the estimates (x {tab['3']['x']:.1f} %, "
                    f"y {tab['3']['y']:.1f} %; best estimate-based value {best:.1f} %).")
    out.append("")
    return "\n".join(out)
