"""The ``compare_laws`` stage: the same scenario, the same seeds, one campaign
per ILC law, one table and one figure.

Settings
--------
block : str
    The learning block every variant runs (``gantry_ilc``, ``humanoid_law_ilc``).
base : dict
    Block settings shared by every variant.
laws : list of {name, settings}
    One variant each: its name in the table and the block settings that
    differ (``law``, ``law_settings``, ...), merged onto ``base``.
max_trials : int
    Trials per variant, the first one included.
stop : str
    ``max-trials`` or ``error-increased`` (the stop rule of seed 000).
after_k : int
    The table's "error after k trials" column: the error of trial k.

Each variant's campaign writes ``<stage>/<law name>/`` like any campaign;
the stage writes ``compare_laws.json``, ``compare_laws.md`` (the table) and
``plots/compare_laws.png`` (learning curves on one axis; the learned error
at the worst channel in each variant's last trial). The block stores that
error as the derived signal ``ilc.eps`` (``store_error: true``, set here).

Each law is a part of the stage (``register_stage(parts=...)``): a study run
with ``--workers N`` runs the laws as nodes of the stage graph, at the same
time, each from the outputs of the stages it reads (the identified models,
computed once), and the table and figure as the node after them; the
sequential study runs them one after another here. Each law's campaign is
the same function of the same inputs either way, so the results are
bit-identical (``tests/test_compare_laws.py``).
"""
from __future__ import annotations

import copy
import time

import numpy as np

from orchestrator.scenario.registry import register_stage
from orchestrator.studies.common import check_keys, pyplot, save_figure, stage_settings, stage_summary

KEYS = ("block", "base", "laws", "max_trials", "stop", "after_k")


def _variants(ctx, s):
    from orchestrator.scenario.registry import BLOCKS, lookup
    where = f"{ctx.scenario.path}:{ctx.stage.loc.line}: stages[{ctx.stage.name}].settings"
    block = s.get("block")
    cls = lookup(BLOCKS, block) if block else None
    if cls is None:
        raise ValueError(f"{where}.block: '{block}' is not a registered block")
    laws = s.get("laws")
    if not isinstance(laws, list) or not laws:
        raise ValueError(f"{where}.laws: a non-empty list of {{name, settings}} is required")
    out, names = [], set()
    keys = getattr(cls, "settings_keys", None)
    for i, v in enumerate(laws):
        v = check_keys(v, ("name", "settings"), f"{where}.laws[{i}]", "compare_laws")
        name = str(v.get("name", ""))
        if not name or name in names or "/" in name:
            raise ValueError(f"{where}.laws[{i}].name: a unique name without '/' is required, got {name!r}")
        names.add(name)
        merged = {**(s.get("base") or {}), **(v.get("settings") or {}), "store_error": True}
        if keys is not None:
            check_keys(merged, keys, f"{where}.laws[{i}].settings", f"block '{block}'")
        out.append((name, merged))
    return block, out


def law_names(st) -> list[str]:
    """The laws of a compare_laws stage, the stage's parts; [] when ``laws`` is not
    a list of unique names (the stage then runs as one piece and reports the error)."""
    laws = (st.settings or {}).get("laws")
    if not isinstance(laws, list):
        return []
    names = [str(v.get("name", "")) if isinstance(v, dict) else "" for v in laws]
    ok = all(n and "/" not in n for n in names) and len(set(names)) == len(names)
    return names if ok else []


def _run_law(ctx, block: str, name: str, settings: dict, max_trials: int, stop: str) -> dict:
    """One law's campaign into ``<stage>/<name>/``: ``{status, message, summary}``."""
    from orchestrator.campaigns.campaign import run_campaign
    from orchestrator.campaigns.rundir import RunDir
    from orchestrator.scenario.types import BlockSpec, CampaignSpec
    scen = copy.copy(ctx.scenario)
    scen.campaign = CampaignSpec(ctx.stage.loc, max_trials, stop, None,
                                 [BlockSpec(block, ctx.stage.loc, settings)])
    ctx.progress.message(f"compare_laws: {name}")
    r = run_campaign(scen, RunDir(ctx.rundir.path / name), initial_tables=ctx.tables_from_earlier(),
                     outputs=ctx.outputs, progress=ctx.progress, stage=f"{ctx.stage.name}/{name}")
    return {"status": r.status, "message": r.message, "summary": r.summary}


@register_stage("compare_laws", reads={}, parts=law_names)
def compare_laws_stage(ctx) -> dict:
    """Run one campaign per law (see the module docstring); returns the table rows.

    With ``ctx.part`` (a concurrent study's node) it runs that law alone and
    returns its :func:`_run_law` result; with ``ctx.part_results`` it uses
    those instead of running the laws."""
    from orchestrator.campaigns.rundir import RunDir, write_json
    t0 = time.monotonic()
    s = stage_settings(ctx, KEYS)
    block, variants = _variants(ctx, s)
    max_trials = int(s.get("max_trials", 11))
    stop = str(s.get("stop", "max-trials"))
    if stop not in ("max-trials", "error-increased"):
        raise ValueError(f"{ctx.scenario.path}: stages[{ctx.stage.name}].settings.stop: "
                         f"max-trials or error-increased, got {stop!r}")
    k = int(s.get("after_k", 5))
    if ctx.part is not None:
        return _run_law(ctx, block, ctx.part, dict(variants)[ctx.part], max_trials, stop)
    done = ctx.part_results or {}
    rows, curves, worst = [], {}, {}
    for name, settings in variants:
        r = done[name] if name in done else _run_law(ctx, block, name, settings, max_trials, stop)
        rd = RunDir(ctx.rundir.path / name)
        summ = r["summary"]
        errs = [t.get("error") for t in summ["trials"]]
        curves[name] = errs
        upd = [t["update_s"] for t in summ["trials"] if "update_s" in t]
        maxu = [t["max_abs_u"] for t in summ["trials"] if "max_abs_u" in t]
        ratios = [t.get("model_error_ratio") for t in summ["trials"] if t.get("model_error_ratio")]
        n_tr = len(errs)
        rows.append({
            "law": name, "status": r["status"], "trials": n_tr, "stopped_because": summ.get("stopped_because"),
            "error_0": errs[0] if errs else None,
            f"error_after_{k}": errs[k] if len(errs) > k else None,
            "final_error": errs[-1] if errs else None,
            "best_error": summ.get("best_error"), "best_trial": summ.get("best_trial"),
            "max_abs_u": max(maxu) if maxu else None,
            "update_s_mean": float(np.mean(upd)) if upd else None,
            "wall_per_trial_s": float(summ.get("wall_time_s", 0.0)) / max(n_tr, 1),
            "model_error_ratio_max": (max(max(v.values()) for v in ratios) if ratios else None),
        })
        worst[name] = _worst_channel(rd, summ)
        if r["status"] != "ok":
            ctx.progress.message(f"compare_laws: {name} failed: {r['message']}")
    write_json(ctx.rundir.path / "compare_laws.json", {"block": block, "after_k": k, "rows": rows,
                                                       "curves": curves})
    (ctx.rundir.path / "compare_laws.md").write_text(table_markdown(rows, k))
    _figure(curves, worst, ctx.rundir.plots_dir, ctx.scenario.name)
    stage_summary(ctx, time.monotonic() - t0, rows=rows)
    return {"rows": rows}


def table_markdown(rows: list, k: int) -> str:
    """The comparison as a Markdown table (errors in the study's metric)."""
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)
    head = ("| law | trials | stopped | error 0 | error after " + str(k) + " | final | best (trial) | "
            "max abs u | update s | wall s/trial | model ratio max |\n" + "|---" * 11 + "|\n")
    lines = [f"| {r['law']} | {r['trials']} | {r['stopped_because']} | {f(r['error_0'], '.4g')} | "
             f"{f(r[f'error_after_{k}'], '.4g')} | {f(r['final_error'], '.4g')} | "
             f"{f(r['best_error'], '.4g')} ({r['best_trial']}) | {f(r['max_abs_u'], '.3g')} | "
             f"{f(r['update_s_mean'], '.3g')} | {f(r['wall_per_trial_s'], '.3g')} | "
             f"{f(r['model_error_ratio_max'], '.3f')} |" for r in rows]
    return head + "\n".join(lines) + "\n"


def _worst_channel(rd, summ):
    """The learned error of the last trial at its worst channel (largest RMS), or None."""
    import h5py
    trials = summ.get("trials") or []
    if not trials:
        return None
    p = rd.trial_path(trials[-1]["index"])
    try:
        with h5py.File(p) as f:
            if "signals/ilc.eps" not in f:
                return None
            e = np.asarray(f["signals/ilc.eps"][()], float)
            members = f["signals/ilc.eps"].attrs.get("members")
    except OSError:
        return None
    e = e[:, None] if e.ndim == 1 else e
    j = int(np.argmax(np.sqrt(np.mean(e ** 2, axis=0))))
    import json
    names = json.loads(members) if isinstance(members, str) else None
    return {"channel": names[j] if names else str(j), "error": e[:, j]}


def _figure(curves, worst, plots_dir, title):
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, errs in curves.items():
        a1.semilogy(range(len(errs)), [np.nan if v is None else v for v in errs], "o-", label=name)
    a1.set_xlabel("trial")
    a1.set_ylabel("error metric (study's unit)")
    a1.legend(fontsize=8)
    a1.grid(True, which="both", alpha=0.3)
    for name, w in worst.items():
        if w is not None:
            a2.plot(w["error"] * 1e3, label=f"{name} ({w['channel']})", lw=0.8)
    a2.set_xlabel("sample")
    a2.set_ylabel("learned error, last trial, worst channel (mm or mrad)")
    a2.legend(fontsize=8)
    plots_dir.mkdir(parents=True, exist_ok=True)
    save_figure(fig, plots_dir / "compare_laws.png", dpi=120, title=f"{title}: ILC laws compared")
