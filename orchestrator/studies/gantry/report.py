"""The study's report (seed 001, section 8): the Table 1 analogue and ``report.md``
with the simulated numbers beside the paper's, and plain statements where the
simulation agrees with the paper's findings and where not, with measured reasons.
Units: the measure (31) in % of the nominal error; um and Hz in the text, labelled.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from orchestrator.studies.gantry.paper import CASE_TITLE, CASES, PAPER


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


def _rel(p: Path, base: Path) -> str:
    try:
        return str(Path(p).relative_to(base))
    except ValueError:
        return os.path.relpath(p, base)


def _fmt(v, nd=1):
    return "-" if v is None else f"{v:.{nd}f}"


def _md_table(header, rows) -> list[str]:
    """A Markdown table (header cells, rows of cells) and the blank line after it."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows] + [""]


def report_markdown(cases, tab, analysis, props, prop_plots, figs, walls, base: Path) -> str:
    """The study's ``report.md``: properties, lifted analysis, Table 1 analogue beside
    the paper's, the paper's findings against this run, measured explanations, figures.

    Parameters
    ----------
    cases : dict
        Case -> :func:`~orchestrator.studies.gantry.case_run.read_case` output.
    tab : dict
        :func:`table1` of the cases, %.
    analysis : dict
        Case -> axis -> ``sigma_bar``, ``rho`` (eq. (16)-(17)).
    props : dict
        Outputs of the gantry_properties stage (resonances Hz, models, estimation RMS m).
    prop_plots : list of pathlib.Path
        Figures of the properties and repeat stages.
    figs : dict
        Key (case or ``fig22``) -> figure paths.
    walls : dict
        Stage -> wall time, s.
    base : pathlib.Path
        The report's directory (links are relative to it).
    """
    L = []
    add = L.append
    add("# Gantry-Tau ILC study (seed 001), simulated\n")
    add("Planar pymunk Gantry-Tau (`plants/gantry_tau`, 1 kHz) under two CascadePPI FMUs "
        "(250 Hz), the 100 mm/s square of section 3.1 with lead-in / learning part / "
        "lead-out, Q/L ILC of eq. (8)-(10), (18)-(22) with L = 0.9 q^5 and Tukey weighting "
        "(r = 100). Numbers below are computed by this run; the paper's are beside them. "
        "Nothing was tuned to reach the paper's numbers; the choices are in "
        "`plants/gantry_tau/README.md` and `orchestrator/studies/gantry/`.\n")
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
        paper3 = [(0.03527, 0.9647), (0.03425, 0.9656), (0.02748, 0.9728)]
        L.extend(_md_table(
            ["motor", "nk", "b", "a (pole)", "static gain", "paper"],
            [[i + 1, m["nk"], f"{float(np.sum(m['b'])):.5f}", _fmt(m.get("pole"), 4),
              f"{m['static_gain']:.3f}", f"q^-5 {pb}/(1 - {pa} q^-1)"]
             for i, (m, (pb, pa)) in enumerate(zip(mm, paper3))]))
    est = props.get("estimation_rms")
    if est:
        add("Estimation error on the nominal square (RMS over the learning part, um), "
            "Fig. 10:\n")
        L.extend(_md_table(["estimate", "x", "y"], [
            [label, f"{1e6 * est[k][0]:.1f}", f"{1e6 * est[k][1]:.1f}"]
            for k, label in (("zkin", "kinematics z_kin"), ("comp", "complementary (23)"),
                             ("kalman", "Kalman (28)")) if k in est]))
    for p in prop_plots:
        add(f"![{p.stem}]({_rel(p, base)})\n")

    add("## Convergence analysis: lifted iteration matrix, eq. (16)-(17)\n")
    L.extend(_md_table(["case", "axis", "sigma-bar (17)", "rho (16)", "paper sigma-bar"], [
        [case, ax, f"{v['sigma_bar']:.3f}", f"{v['rho']:.3f}", PAPER["sigma"][case]]
        for case in CASES for ax, v in (analysis.get(case) or {}).items()]))

    add("## Table 1 analogue: tool-side measure (31), mean of iterations 5-10\n")
    shown = [c for c in CASES if c in tab]
    L.extend(_md_table([""] + [CASE_TITLE[c] for c in shown], [
        [ax] + [f"{tab[c][ax]:.1f} % (paper {PAPER['table1'][c][j]} %)" for c in shown]
        for j, ax in enumerate(("x", "y"))]))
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
