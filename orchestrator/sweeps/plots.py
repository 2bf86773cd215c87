"""Figures and report.md of a sweep, from ``sweep.json`` alone.

* ``plots/<metric>__vs__<axis>.png``: each numeric metric against each axis:
  every finished variant as a dot, and per axis value the median and the
  5-95 % band over the variants that share it (over the seeds, and over the
  other axes if there are any).
* ``plots/learning_curves[_<stage>].png``: the learning block's metric per
  trial, one median line and 5-95 % band per group (variants equal in every
  axis but the seed).
* ``report.md``: per group, each metric's median and 5-95 % range over its
  seeds (and its count), per-element arrays (the humanoid's per-joint error
  reduction) as a table; a ``paper`` column from the scenario's
  ``report: {sweep: {paper: {metric: text}}}`` where given.

Bands are percentiles of the finished variants (``studies.common.band``:
``numpy.percentile`` of the finite values, linear interpolation; so with 2
variants in a group the band is 5 % and 95 % of the way between them, not
their range).

An axis whose values are mappings or lists (a whole parameter block, a
member list) groups and labels its variants by each value's JSON text
(sorted keys): unhashable values cannot be group keys themselves.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..studies.common import BAND, band, pyplot, save_figure  # noqa: F401 - band: the API
from .results import with_unit

DPI = 120


def _numeric(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _level(x):
    """An axis value as a group key: itself, or for a mapping or a list (unhashable) its
    JSON text with sorted keys, stable over runs and equal for equal values."""
    return json.dumps(x, sort_keys=True) if isinstance(x, (dict, list)) else x


def _groups(doc: dict, done: list) -> dict:
    keys = [a["key"] for a in doc["axes"] if a["kind"] != "seeds"]
    out: dict = {}
    for v in done:
        out.setdefault(tuple(_level(v["values"].get(k)) for k in keys), []).append(v)
    return out


def _label(doc: dict, group: tuple) -> str:
    """``K_theta.scale=0.25, seed=3``: the last two segments of each key path."""
    keys = [a["key"] for a in doc["axes"] if a["kind"] != "seeds"]
    return ", ".join(f"{'.'.join(k.split('.')[-2:])}={_fmt(v) if _numeric(v) else v}"
                     for k, v in zip(keys, group)) or "all"


def write_plots(out) -> list[Path]:
    """Write ``plots/`` and ``report.md`` of the sweep in ``out``; returns the files."""
    out = Path(out)
    doc = json.loads((out / "sweep.json").read_text())
    done = [v for v in doc["variants"] if v["status"] == "done"]
    plots = out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    files = []
    if done:
        files += _metric_figures(doc, done, plots)
        files += _curve_figures(doc, done, plots)
    files.append(_report(doc, done, out))
    return files


def _metrics(done: list) -> list[str]:
    names: list[str] = []
    for v in done:
        names += [k for k, x in v["metrics"].items() if _numeric(x) and k not in names]
    return names


def _metric_figures(doc, done, plots: Path) -> list[Path]:
    plt = pyplot()
    files = []
    for ax in doc["axes"]:
        key = ax["key"]
        xs_all = [_level(v["values"][key]) for v in done]
        numeric = all(_numeric(x) for x in xs_all)
        levels = sorted(set(xs_all), key=lambda x: (not _numeric(x), x if _numeric(x) else str(x)))
        pos = {x: (x if numeric else i) for i, x in enumerate(levels)}
        for m in _metrics(done):
            fig, a = plt.subplots(figsize=(5.5, 3.6))
            a.plot([pos[x] for x in xs_all], [v["metrics"].get(m) if _numeric(
                v["metrics"].get(m)) else np.nan for v in done], ".", color="0.55", ms=5,
                label="variants")
            stats = [band(v["metrics"].get(m) for v, vx in zip(done, xs_all) if vx == x)
                     for x in levels]
            px = [pos[x] for x in levels]
            a.fill_between(px, [s[1] for s in stats], [s[2] for s in stats], alpha=0.25,
                           color="C0", label=f"{BAND[0]:g}-{BAND[1]:g} %")
            a.plot(px, [s[0] for s in stats], "o-", color="C0", label="median")
            if not numeric:
                a.set_xticks(px, [str(x) for x in levels], rotation=30)
            a.set_xlabel(with_unit(key, ax.get("unit")))
            a.set_ylabel(with_unit(m, _unit(doc, m)))
            a.legend(fontsize=7)
            name = f"{_safe(m)}__vs__{_safe(key)}.png"
            files.append(save_figure(fig, plots / name, dpi=DPI,
                                     title=f"{m} against {key} ({len(done)} variants)"))
    return files


def _curve_figures(doc, done, plots: Path) -> list[Path]:
    plt = pyplot()
    files = []
    names: list[str] = []
    for v in done:
        names += [c for c in v.get("curves", {}) if c not in names]
    for c in names:
        fig, a = plt.subplots(figsize=(5.5, 3.6))
        for j, (g, members) in enumerate(sorted(_groups(doc, done).items(), key=lambda t: str(t[0]))):
            curves = [m["curves"].get(c) or [] for m in members]
            n = max((len(x) for x in curves), default=0)
            if n == 0:
                continue
            arr = np.full((len(curves), n), np.nan)
            for i, x in enumerate(curves):
                arr[i, :len(x)] = [np.nan if e is None else e for e in x]
            stats = [band(arr[:, k]) for k in range(n)]
            t = np.arange(1, n + 1)
            a.fill_between(t, [s[1] for s in stats], [s[2] for s in stats], alpha=0.2,
                           color=f"C{j}")
            a.plot(t, [s[0] for s in stats], "o-", ms=3, color=f"C{j}",
                   label=f"{_label(doc, g)} (n={len(members)})")
        a.set_xlabel("trial")
        a.set_ylabel(with_unit(f"{c + '.' if c else ''}error (learning block's metric)",
                               _unit(doc, f"{c + '.' if c else ''}best_error")))
        a.legend(fontsize=7)
        name = f"learning_curves{'_' + _safe(c) if c else ''}.png"
        files.append(save_figure(fig, plots / name, dpi=DPI, title=f"learning curves: median, "
                                 f"{BAND[0]:g}-{BAND[1]:g} % band over seeds"))
    return files


def _unit(doc: dict, metric: str) -> str | None:
    """SI unit of a metric (``sweep.json`` ``metric_units``; None if not given)."""
    return (doc.get("metric_units") or {}).get(metric)


def _safe(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in s)


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return f"{x:.4g}"


def _report(doc, done, out: Path) -> Path:
    settings = _report_settings(doc)
    paper = settings.get("paper", {}) or {}
    shown = settings.get("metrics") or _metrics(done)
    c = doc.get("counts", {})
    lines = [f"# Sweep of {doc['scenario']}: {doc['n_variants']} variants", "",
             f"{c.get('done', 0)} done, {c.get('failed', 0)} failed, {c.get('pending', 0)} "
             f"not run; wall time {doc.get('wall_time_s', 0):.0f} s. Axes:", ""]
    if c.get("pending", 0):
        # an interrupted sweep (or one still running): say so before any number
        lines[2:2] = [f"**Partial:** {c['pending']} of {doc['n_variants']} variants are "
                      f"missing (not run, or interrupted); the numbers below are over the "
                      f"{c.get('done', 0)} finished. `cosim run --resume "
                      f"{out}` runs the missing ones.", ""]
    lines += [f"- `{a['key']}` ({a['kind']}{', ' + a['unit'] if a.get('unit') else ''}): {', '.join(_fmt(x) if _numeric(x) else str(_level(x)) for x in a['values'][:10])}"
              + (" ..." if len(a["values"]) > 10 else "") for a in doc["axes"]]
    if doc.get("overrides"):
        lines += ["", "Overrides: " + "; ".join(f"{o} " + ", ".join(f"{k}={v}" for k, v in d.items())
                                              for o, d in doc["overrides"])]
    lines += ["", f"Per group (equal in every axis but the seed): median [{BAND[0]:g} %, "
              f"{BAND[1]:g} %] over its variants.", ""]
    groups = sorted(_groups(doc, done).items(), key=lambda t: str(t[0]))
    head = ["metric"] + (["paper"] if paper else []) + [f"{_label(doc, g)} (n={len(m)})"
                                                        for g, m in groups]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in shown:
        row = [with_unit(m, _unit(doc, m))] + ([str(paper.get(m, ""))] if paper else [])
        for g, members in groups:
            med, lo, hi = band(v["metrics"].get(m) for v in members)
            row.append(f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]")
        lines.append("| " + " | ".join(row) + " |")
    for arr_name in sorted({k for v in done for k in v.get("arrays", {}) if not k.endswith("joints")}):
        names_key = arr_name.rsplit(".", 1)[0] + ".joints" if "." in arr_name else "joints"
        labels = next((v["arrays"][names_key] for v in done if names_key in v.get("arrays", {})),
                      None)
        n = max(len(v["arrays"].get(arr_name) or []) for v in done)
        labels = labels or [str(i) for i in range(n)]
        u = _unit(doc, arr_name)
        lines += ["", f"`{arr_name}`{' (' + u + ')' if u else ''} per element: median "
                  f"[{BAND[0]:g} %, {BAND[1]:g} %]"
                  + (f" (paper: {paper[arr_name]})" if arr_name in paper else ""), "",
                  "| | " + " | ".join(_label(doc, g) for g, _ in groups) + " |",
                  "|---|" + "---|" * len(groups)]
        for i, lab in enumerate(labels[:n]):
            row = [lab]
            for g, members in groups:
                med, lo, hi = band((v["arrays"].get(arr_name) or [None] * n)[i] for v in members)
                row.append(f"{_fmt(med)} [{_fmt(lo)}, {_fmt(hi)}]")
            lines.append("| " + " | ".join(row) + " |")
    failed = [v for v in doc["variants"] if v["status"] == "failed"]
    if failed:
        lines += ["", "## Failed variants", ""]
        lines += [f"- `{v['id']}` {v['values']}: {v['message'].splitlines()[0] if v['message'] else ''}"
                  for v in failed]
    lines += ["", "Figures: `plots/` (each metric against each axis; learning curves with "
              "their bands). Data: `sweep.csv`, `sweep.json`, `variants/<id>/`.", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _report_settings(doc) -> dict:
    from ..scenario.load import compose_file
    from ..scenario.spec import plain
    from ..scenario.types import ScenarioError
    try:                                  # the file merged over its base, as it ran
        rep = (plain(compose_file(doc["scenario_file"])[0]) or {}).get("report") or {}
        return rep.get("sweep", {}) or {}
    except (OSError, ValueError, AttributeError, ScenarioError):
        return {}
