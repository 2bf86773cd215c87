"""Identification of section 4 (controllers.identification): the motor ARX
models of eq. (3) from the step experiments, and the black-box tool models in
the roles of eq. (4)-(6), stored as JSON-able lfilter coefficients.

Choices where the paper is silent: the black-box models are SISO
output-error fits on the diagonal, with the paper's orders: (5) nf = nb = 7,
(4) 6, (6) 10; (4)-(5) from PRBS data (the last PRBS run validates), (6)
from the nominal square as in the paper (or from PRBS, ``kin_model_from``).
"""
from __future__ import annotations

import numpy as np


def model_record(m) -> dict:
    """A :class:`controllers.identification.PolynomialModel` as JSON-able lfilter
    coefficients (``b``, ``a`` in powers of q^-1), its orders, delay (samples),
    structure and residual RMS (unit of y)."""
    b, a = m.ba()
    return {"b": b.tolist(), "a": a.tolist(), "nk": int(m.nk), "nb": int(m.b.size),
            "na": int(m.a.size - 1), "structure": m.structure,
            "residual_rms": float(m.residual_rms)}


def fit_percent(y, y_model) -> float:
    """Normalised fit ``100 (1 - |y - y_m| / |y - mean y|)``, % (System Identification Toolbox).

    Examples
    --------
    >>> fit_percent([0.0, 1.0, 2.0], [0.0, 1.0, 2.0]), fit_percent([0.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    (100.0, 0.0)
    """
    y = np.asarray(y, float)
    return float(100.0 * (1.0 - np.linalg.norm(y - y_model) / np.linalg.norm(y - y.mean())))


def record_ba(record: dict) -> tuple:
    """``(b, a)`` arrays of a stored model record (lfilter, powers of q^-1)."""
    return np.asarray(record["b"], float), np.asarray(record["a"], float)


def tool_model(models: dict, key: str, axis: int) -> tuple:
    """``(b, a)`` of the identified tool model ``key`` (``ref_to_tool``,
    ``ref_to_kin``, ``kin_to_tool``) of axis 0 (x) or 1 (y), m/m."""
    try:
        return record_ba(models["tool_models"][key]["xy"[axis]])
    except KeyError:
        raise ValueError(f"gantry study: identified model '{key}' ({'xy'[axis]}) missing from "
                         f"the properties stage outputs") from None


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
        Delays tried, samples; the least residual wins (paper: nk = 5).

    Returns
    -------
    list of dict
        Per motor: ``b``, ``a`` (lfilter, powers of q^-1), ``nk``,
        ``fit_validation`` (%), ``pole`` (first order, else None) and
        ``static_gain`` (rad/rad).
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
        rec = model_record(m)
        if val is not None:
            # validate on deviations from the level before the down step
            y0, u0 = val[0][0], val[1][0]
            rec["fit_validation"] = fit_percent(val[0] - y0, m.simulate(val[1] - u0))
        rec["pole"] = m.pole if m.a.size == 2 else None
        rec["static_gain"] = float(m.static_gain)
        out.append(rec)
    return out


def identify(data: dict, s: dict) -> dict:
    """Models of sections 4.1-4.2 from the experiments of :func:`run_experiments`.

    Parameters
    ----------
    data : dict
        Output of :func:`orchestrator.studies.gantry.experiments.run_experiments`.
    s : dict
        gantry_properties settings (``motor_model``, ``tool_model``,
        ``ref_kin_model``, ``kin_model``, ``kin_model_from``).

    Returns
    -------
    dict
        ``motor_models`` (eq. (3)), ``tool_models`` with ``ref_to_tool`` (role
        of (5)), ``ref_to_kin`` (role of (4)) and ``kin_to_tool`` (role of (6)),
        per axis.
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
            rec = model_record(m)
            v = prbs[-1]
            rec["fit_validation"] = fit_percent(v[yk][:, ax], m.simulate(v["r"][:, ax]))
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
        rec = model_record(m)
        rec["data"] = src
        rec["fit_validation"] = fit_percent(other["z"][:, ax], m.simulate(other["zkin"][:, ax]))
        tools["kin_to_tool"][axn] = rec
    out["tool_models"] = tools
    return out
