"""Pieces every study's stages need: checked settings, the stage summary, a
trial that must succeed, the manifest, and the matplotlib start and end of a
figure. Science stays in ``controllers``; this is glue only."""
from __future__ import annotations

import difflib
from pathlib import Path


def stage_settings(ctx, allowed) -> dict:
    """A copy of the stage's settings, refusing unknown keys.

    Parameters
    ----------
    ctx : orchestrator.campaign.StageContext
        The stage (its scenario path, name and kind go into the message).
    allowed : iterable of str
        The keys the stage knows.

    Raises
    ------
    ValueError
        Naming the scenario file, ``stages[<name>].settings``, each unknown
        key with the closest valid one, and the valid keys.
    """
    allowed = tuple(allowed)
    s = dict(ctx.settings or {})
    bad = [k for k in s if k not in allowed]
    if bad:
        hints = [f"'{k}'" + (f" (did you mean '{m[0]}'?)" if (m := difflib.get_close_matches(
            k, allowed, 1)) else "") for k in bad]
        raise ValueError(f"{ctx.scenario.path}: stages[{ctx.stage.name}].settings: unknown "
                         f"key(s) {', '.join(hints)} for kind '{ctx.stage.kind}' "
                         f"(valid: {', '.join(allowed)})")
    return s


def stage_summary(ctx, wall: float, **extra) -> None:
    """summary.json of a stage that is not a campaign: no trials of its own,
    the ``extra`` keys and its own wall time, s."""
    ctx.rundir.write_summary({"scenario": ctx.scenario.name, "trials": [], "best_trial": None,
                              "stopped_because": "max-trials", **extra, "wall_time_s": wall})


def write_manifest(ctx, system) -> None:
    """manifest.json of a stage that runs trials (scenario and FMU hashes, seeds)."""
    from orchestrator.system import derive_seed
    seeds = {n: derive_seed(ctx.scenario.seed, n) for n in system.wiring.instances}
    ctx.rundir.write_manifest(ctx.scenario, system.fmu_files(), seeds, stage=ctx.stage.name)


def run_checked(ctx, system, index: int, tables: dict, what: str, *, keep_failed: bool = False):
    """``ctx.run_trial`` that raises if the trial failed (the stage cannot go on).

    Parameters
    ----------
    ctx : orchestrator.campaign.StageContext
        The stage running the trial.
    system : orchestrator.system.System
        Built system.
    index : int
        Trial index.
    tables : dict
        Source name -> table for this trial.
    what : str
        The trial in the message (``nominal run``).
    keep_failed : bool
        Write the failed trial to the run directory before raising (its
        signals up to the failure and the FMU log are kept for the user).
    """
    res = ctx.run_trial(system, index, tables)
    if res.status != "ok":
        if keep_failed:
            ctx.rundir.write_trial(res)
        raise RuntimeError(f"{what} failed: {res.error}")
    return res


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (stages run without a display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(fig, path: Path, *, dpi: int, title: str | None = None) -> Path:
    """Optional title, tight layout, write and close: the end of every study figure."""
    if title is not None:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path
