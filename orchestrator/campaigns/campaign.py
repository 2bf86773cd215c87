"""Campaigns (trial -> between-trial blocks -> next trial) and stages.

A campaign runs trials until the stop rule of ``campaign.stop`` fires on the
learning block's metric (``error-increased``: the first rise, seed 000
section IV-A; ``converged``: relative decrease below ``tolerance``;
``max-trials``: never early), a block returns a stop reason, a trial fails
(``failed``), or ``max_trials`` is reached. The best trial (lowest metric) and
its command are kept (``best_command.h5``).

Every trial is written to the run directory as soon as it ends, and written
again with the next command and the blocks' state once the blocks ran, so
``resume`` restarts from the last finished trial: a trial whose next command
is missing gets its blocks run again on the stored signals.

A scenario with ``stages:`` runs them in order, each in its own run
directory ``OUT/<stage name>/``; ``OUT/study.json`` lists them with their
wall times and the stages each depends on (``campaigns/stage_graph.py``). Stage kinds:
``campaign``, ``trial`` (one trial, no blocks), or a procedure registered
with :func:`orchestrator.scenario.registry.register_stage`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..running.system import System, derive_seed
from ..running.trial import TrialResult, run_trial
from ..scenario import registry
from ..scenario.registry import BlockOutput
from ..scenario.types import Scenario, StageSpec
from .progress import Progress
from .rundir import RunDir, write_json


#: the running summary.json is rewritten after every trial up to this many trials,
#: then at most once every SUMMARY_EVERY_S seconds (the final one, and the one of a
#: failed trial, are always written)
SUMMARY_EVERY_TRIAL = 100
SUMMARY_EVERY_S = 1.0


class CampaignFailed(RuntimeError):
    """A block raised: the campaign stops with ``stopped_because='failed'``."""


@dataclass
class BlockContext:
    """What a block sees when it is constructed."""

    scenario: Scenario
    system: System
    #: outputs of earlier stages, by stage name
    outputs: dict = field(default_factory=dict)
    rundir: RunDir | None = None

    def source_rate(self, source: str) -> float:
        return float(self.scenario.sources[source].rate)


@dataclass
class CampaignState:
    """Passed to every block's ``update``."""

    trial: int
    metrics: list[float | None]
    tables: dict[str, np.ndarray]          # the tables played in this trial
    best_trial: int | None = None


@dataclass
class CampaignResult:
    summary: dict
    best_tables: dict[str, np.ndarray]
    status: str                            # "ok" or "failed"
    message: str = ""


def _stop_rule(camp):
    if camp.stop == "max-trials" or not camp.blocks:
        return None                # no learning block, no metric to stop on
    from controllers.ilc import StopRule
    return StopRule(camp.max_trials, camp.tolerance if camp.stop == "converged" else None)


def run_campaign(scenario: Scenario, rundir: RunDir, *, system: System | None = None,
                 initial_tables: dict | None = None, outputs: dict | None = None,
                 resume: bool = False, progress: Progress | None = None,
                 stage: str | None = None) -> CampaignResult:
    """Run (or resume) the campaign of ``scenario`` into ``rundir``.

    Parameters
    ----------
    scenario : Scenario
        With ``campaign:``; without it a single trial is run.
    rundir : RunDir
        Created if needed.
    initial_tables : dict of str to ndarray, optional
        Source tables of the first trial (from an earlier stage).
    resume : bool
        Continue from the trials already in ``rundir``.

    Returns
    -------
    CampaignResult
    """
    progress = progress or Progress(quiet=True)
    camp = scenario.campaign
    max_trials = camp.max_trials if camp is not None else 1
    own_system = system is None
    t0 = time.monotonic()
    rundir.create()
    system = system or System(scenario, log_dir=rundir.path / "logs")
    try:
        if not (resume and (rundir.path / "manifest.json").is_file()):
            seeds = {n: derive_seed(scenario.seed, n) for n in system.wiring.instances}
            rundir.write_manifest(scenario, system.fmu_files(), seeds, stage=stage)
        ctx = BlockContext(scenario, system, outputs or {}, rundir)
        blocks = []
        for j, b in enumerate(camp.blocks if camp else []):
            try:
                blocks.append(registry.BLOCKS[b.block](b.settings, ctx))
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as e:  # noqa: BLE001 - bad settings are bad input, named by line
                from ..scenario.types import ScenarioError
                raise ScenarioError([f"{b.loc}: campaign.blocks[{j}] ({b.block}): "
                                     f"{type(e).__name__}: {e}"]) from e
        rule = _stop_rule(camp) if camp is not None else None
        entries: list[dict] = []
        metrics: list[float | None] = []
        tables = {k: v.copy() for k, v in system.tables.items()}
        tables.update({k: np.asarray(v, float) for k, v in (initial_tables or {}).items()})
        best, best_tables = None, None
        metric_unit = None
        stopped, status, message = None, "ok", ""
        wall_before = 0.0
        start = 0
        if resume:
            prev = rundir.summary() or {}
            wall_before = float(prev.get("wall_time_s") or 0.0)
            done = rundir.finished_trials()
            for n, i in enumerate(done):
                rec = rundir.read_trial(i)
                res = rec["result"]
                if res.status != "ok":
                    # a failed trial is work to redo, not a result: resume from it
                    done = done[:n]
                    break
                if rec["next_tables"] is None and i == done[-1]:
                    # interrupted between the trial and its blocks: run them now
                    if i > 0:
                        _restore_blocks(blocks, rundir.read_trial(i - 1)["block_state"])
                    out = _run_blocks(blocks, res, CampaignState(i, metrics, res.tables, best))
                    rec["metric"], rec["next_tables"] = out.metric, _merged(res.tables, out.tables)
                    rec["block_state"] = [_get_state(b) for b in blocks]
                    rundir.write_trial(res, out.metric, rec["next_tables"], rec["block_state"],
                                       out.signals, out.info, out.stop)
                    rec["info"], rec["stop"] = out.info, out.stop
                metric_unit = (rundir.summary() or {}).get("metric_unit", metric_unit)
                entry, m = _entry(res, rec["metric"], rec.get("info", {}))
                entries.append(entry)
                metrics.append(m)
                if m is not None and (best is None or m < metrics[best]):
                    best, best_tables = i, res.tables
                if rule is not None and m is not None and not rule.stopped:
                    if rule.observe(m):
                        stopped = stopped or rule.stopped_because
                if rec.get("stop"):
                    stopped = stopped or rec["stop"]
                if rec["next_tables"] is not None:
                    tables = rec["next_tables"]
                start = i + 1
            if done:
                _restore_blocks(blocks, rundir.read_trial(done[-1])["block_state"])
            if start >= max_trials and stopped is None:
                stopped = "max-trials"

        def summary(final: bool):
            return {
                "scenario": scenario.name, "stage": stage,
                "trials": entries, "best_trial": best,
                "best_error": None if best is None else metrics[best],
                "stopped_because": stopped,
                "status": ("done" if status == "ok" else "failed") if final else "running",
                "n_trials": len(entries), "max_trials": max_trials,
                "wall_time_s": wall_before + time.monotonic() - t0,
                "base_rate_hz": str(system.base_rate), "duration_s": float(scenario.duration_s),
                "message": message,
                **({"metric_unit": metric_unit} if metric_unit else {}),
                **({"member_models": system.member_models()} if system.member_models() else {}),
            }

        i = start
        last_summary = -math.inf
        while stopped is None and i < max_trials:
            progress.start_trial(i, max_trials, position=i)
            res = run_trial(system, i, tables, progress=progress.within)
            progress.end_trial(res)
            rundir.write_trial(res)               # the data are safe from here on
            if res.status != "ok":
                entry, _ = _entry(res, None, {})
                entries.append(entry)
                metrics.append(None)
                stopped, status, message = "failed", "failed", str(res.error)
                rundir.write_summary(summary(False))
                break
            try:
                out = _run_blocks(blocks, res, CampaignState(i, metrics, res.tables, best))
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as e:  # noqa: BLE001 - a failing block fails the campaign
                entry, _ = _entry(res, None, {})
                entries.append(entry)
                metrics.append(None)
                stopped, status = "failed", "failed"
                message = f"block failed after trial {i}: {type(e).__name__}: {e}"
                rundir.write_summary(summary(False))
                break
            nxt = _merged(res.tables, out.tables)
            rundir.write_trial(res, out.metric, nxt, [_get_state(b) for b in blocks], out.signals,
                               out.info, out.stop)
            entry, m = _entry(res, out.metric, out.info)
            entries.append(entry)
            metrics.append(m)
            metric_unit = out.metric_unit or metric_unit
            if m is not None and (best is None or m < metrics[best]):
                best, best_tables = i, res.tables
                rundir.write_best(best_tables, best)
            progress.metric(i, m, best, metric_unit)
            if rule is not None and m is not None and rule.observe(m):
                stopped = rule.stopped_because
            if out.stop:
                stopped = stopped or out.stop
            tables = nxt
            # past SUMMARY_EVERY_TRIAL trials, the running summary at most every
            # SUMMARY_EVERY_S: it lists every trial, so rewriting it after each one made a
            # long campaign quadratic (10,000 short trials: 65 s per 1,000 trials at the
            # start, 125 s at 2,000, ...); the trial files are the record --resume reads
            now = time.monotonic()
            if len(entries) <= SUMMARY_EVERY_TRIAL or now - last_summary >= SUMMARY_EVERY_S:
                rundir.write_summary(summary(False))
                last_summary = now
            i += 1
        if stopped is None:
            stopped = "max-trials"
        if best is None and entries and status == "ok":
            best = len(entries) - 1
        if best_tables is not None:
            rundir.write_best(best_tables, best)
        s = summary(True)
        rundir.write_summary(s)
        return CampaignResult(s, best_tables or {}, status, message)
    finally:
        if own_system:
            system.close()


def _merged(tables: dict, new: dict) -> dict:
    out = {k: np.array(v, float) for k, v in tables.items()}
    out.update({k: np.asarray(v, float) for k, v in (new or {}).items()})
    return out


def _entry(res: TrialResult, metric, info: dict):
    m = None if metric is None or not math.isfinite(float(metric)) else float(metric)
    e = {"index": res.index, "error": m, "status": res.status, "t_end_s": res.t_end}
    if res.seeds:                 # per-trial noise: which seed each instance had (rundir.py)
        e["seeds"] = dict(res.seeds)
    e.update({k: v for k, v in (info or {}).items() if k not in e})
    return e, (float(metric) if metric is not None else None)


def _run_blocks(blocks, res: TrialResult, state: CampaignState) -> BlockOutput:
    out = BlockOutput()
    for b in blocks:
        o = b.update(res, state)
        if o is None:
            continue
        out.tables.update(o.tables or {})
        if o.metric is not None:
            out.metric = o.metric
            out.metric_unit = o.metric_unit
        out.stop = out.stop or o.stop
        out.info.update(o.info or {})
        for k, v in (o.signals or {}).items():
            res.add_signal(k, v)            # later blocks see the derived signals
            out.signals[k] = v
    return out


def _get_state(block) -> dict:
    fn = getattr(block, "get_state", None)
    return fn() if fn is not None else {}


def _restore_blocks(blocks, states):
    for b, st in zip(blocks, states or []):
        fn = getattr(b, "set_state", None)
        if fn is not None and st:
            fn(st)


# ------------------------------------------------------------------------------------------
# stages


@dataclass
class StageContext:
    """What a stage procedure gets."""

    stage: StageSpec
    scenario: Scenario
    rundir: RunDir
    outputs: dict
    progress: Progress
    resume: bool = False
    #: the one part of the stage to run (a concurrent study's node), or None: all of it
    part: str | None = None
    #: part name -> its result, computed by the part nodes (a concurrent study's join)
    part_results: dict | None = None

    @property
    def settings(self) -> dict:
        return self.stage.settings

    def build_system(self, scenario: Scenario | None = None) -> System:
        return System(scenario or self.scenario, log_dir=self.rundir.path / "logs")

    def run_trial(self, system: System, index: int = 0, tables: dict | None = None,
                  of: int | None = None) -> TrialResult:
        """Run one trial with progress output (``of``: how many the procedure runs)."""
        self.progress.start_trial(index, of)
        res = run_trial(system, index, tables, progress=self.progress.within)
        self.progress.end_trial(res)
        return res

    def tables_from_earlier(self) -> dict:
        out = {}
        for name in self.stage.tables_from:
            out.update(self.outputs.get(name, {}).get("tables", {}))
        return out


@dataclass
class StageRun:
    """What one stage did (:func:`run_stage`)."""

    status: str                      # "ok" or "failed"
    message: str
    #: what later stages read (``ctx.outputs[name]``)
    outputs: dict
    #: this stage's own wall time, s
    wall_time_s: float


def stage_done(rd: RunDir) -> bool:
    """The stage in ``rd`` finished (a resumed study does not run it again)."""
    prev = rd.summary()
    return prev is not None and prev.get("status") == "done" \
        and prev.get("stopped_because") != "failed"


def run_stage(st: StageSpec, out: Path, outputs: dict, *, resume: bool = False,
              progress: Progress | None = None, part: str | None = None,
              part_results: dict | None = None) -> StageRun:
    """Run one stage of a study into ``out/<stage name>/``.

    Parameters
    ----------
    st : StageSpec
        The stage (its ``scenario`` has the stage's overrides applied).
    out : Path
        The study directory.
    outputs : dict
        Stage name -> outputs of the stages it may read (:func:`run_study`
        passes those it depends on, :mod:`orchestrator.campaigns.stage_graph`).
    part : str, optional
        Run only this part of a stage kind registered with ``parts``: the
        returned outputs are the part's result; nothing of the stage itself
        (summary, outputs files) is written.
    part_results : dict, optional
        Part name -> the :class:`StageRun` fields of each part run before
        (``status``, ``message``, ``outputs``): the stage joins them. A failed
        part fails the stage with its message.
    """
    progress = progress or Progress(quiet=True)
    t0 = time.monotonic()
    rd = RunDir(Path(out) / st.name)
    ctx = StageContext(st, st.scenario, rd, outputs, progress, resume, part,
                       None if part_results is None
                       else {k: v["outputs"] for k, v in part_results.items()})
    if part is not None:
        rd.create()
        try:
            res = registry.STAGES[st.kind](ctx) or {}
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as e:  # noqa: BLE001 - the part fails, its stage reports it
            return StageRun("failed", _failure_message(e), {}, time.monotonic() - t0)
        return StageRun("ok", "", res, time.monotonic() - t0)
    tables = ctx.tables_from_earlier()
    if st.kind in ("campaign", "trial"):
        r = run_campaign(st.scenario if st.kind == "campaign" else _single(st.scenario), rd,
                         initial_tables=tables, outputs=outputs, resume=resume,
                         progress=progress, stage=st.name)
        return StageRun(r.status, r.message, {"tables": r.best_tables, "summary": r.summary},
                        time.monotonic() - t0)
    rd.create()
    fn = registry.STAGES[st.kind]
    bad = [(k, v) for k, v in (part_results or {}).items() if v["status"] != "ok"]
    try:
        if bad:        # as the sequential stage, which stops at the part that raised
            res, status, message = {}, "failed", bad[0][1]["message"]
        else:
            res = fn(ctx) or {}
            status, message = "ok", ""
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as e:  # noqa: BLE001 - reported as a failed stage
        res, status, message = {}, "failed", _failure_message(e)
    _save_outputs(rd, res)
    s = rd.summary() or {}
    s.setdefault("scenario", st.scenario.name)
    s.setdefault("trials", [])
    s.setdefault("best_trial", None)
    s.setdefault("stopped_because", "failed" if status != "ok" else "max-trials")
    s.update({"stage": st.name, "kind": st.kind, "status": "done" if status == "ok"
              else "failed", "message": message})
    s.setdefault("wall_time_s", time.monotonic() - t0)
    rd.write_summary(s)
    return StageRun(status, message, res, time.monotonic() - t0)


def _failure_message(e: Exception) -> str:
    from ..units.protocol import UnitError
    return str(e) if isinstance(e, UnitError) else f"{type(e).__name__}: {e}"


def study_head(scenario: Scenario) -> dict:
    """The keys of ``study.json`` besides its stages and wall time."""
    return {"scenario": scenario.name, "scenario_file": str(scenario.path),
            "scenario_sha256": scenario.sha256, "overrides": scenario.overrides}


def stage_entry(st: StageSpec, status: str, graph: dict, wall_time_s: float | None = None,
                message: str = "") -> dict:
    """A stage's entry in ``study.json``: status (ok, failed, done = finished in an
    earlier run, skipped = a stage it depends on failed), the stages it reads, its
    wall time (s, this run's)."""
    e = {"name": st.name, "kind": st.kind, "status": status, "run_dir": st.name,
         "depends_on": list(graph.get(st.name, []))}
    if wall_time_s is not None:
        e["wall_time_s"] = wall_time_s
    if message:
        e["message"] = message
    return e


def study_outcome(listing: list[dict]) -> tuple[str, str]:
    """("ok", "") or ("failed", what failed and which stages were skipped for it)."""
    failed = [e for e in listing if e["status"] == "failed"]
    if not failed:
        return "ok", ""
    parts = [f"stage '{e['name']}': {e.get('message', '')}" for e in failed]
    skipped = [e["name"] for e in listing if e["status"] == "skipped"]
    if skipped:
        parts.append(f"skipped, as they depend on a failed stage: {', '.join(skipped)}")
    return "failed", "; ".join(parts)


def run_study(scenario: Scenario, out: Path, *, resume: bool = False,
              progress: Progress | None = None) -> tuple[str, str]:
    """Run a scenario: its stages, or its single campaign, into ``out``.

    Stages run one after another in the scenario's order. A stage sees the
    outputs of the stages it depends on (:func:`stage_graph.stage_graph`);
    when one fails, the stages that depend on it are skipped (``study.json``
    names them) and the others still run. ``study.json`` gives each stage's
    wall time. :func:`orchestrator.sweeps.stages.run_study_concurrent` runs
    independent stages at the same time.

    Returns
    -------
    status : str
        "ok" or "failed".
    message : str
        What failed.
    """
    from .stage_graph import ancestors, stage_graph
    progress = progress or Progress(quiet=True)
    out = Path(out)
    if not scenario.stages:
        r = run_campaign(scenario, RunDir(out), resume=resume, progress=progress)
        return r.status, r.message
    out.mkdir(parents=True, exist_ok=True)
    graph = stage_graph(scenario)
    outputs: dict = {}
    listing = []
    t0 = time.monotonic()
    head = study_head(scenario)
    if not (resume and (out / "study.json").is_file()):
        write_json(out / "study.json", {**head, "stages": [], "wall_time_s": 0.0})
    bad: dict[str, str] = {}                 # stage -> the failed stage it depends on
    for number, st in enumerate(scenario.stages, 1):
        rd = RunDir(out / st.name)
        if resume and stage_done(rd):
            outputs[st.name] = _load_outputs(rd)
            listing.append(stage_entry(st, "done", graph))
            continue
        deps = ancestors(graph, st.name)
        failed_dep = next((d for d in deps if d in bad), None)
        if failed_dep is not None:
            bad[st.name] = bad[failed_dep]
            listing.append(stage_entry(st, "skipped", graph, message=f"depends on stage "
                                       f"'{bad[failed_dep]}', which failed"))
        else:
            progress.stage(number, len(scenario.stages), st.name, st.kind)
            r = run_stage(st, out, {d: outputs[d] for d in deps}, resume=resume,
                          progress=progress)
            outputs[st.name] = r.outputs
            if r.status != "ok":
                bad[st.name] = st.name
            listing.append(stage_entry(st, r.status, graph, r.wall_time_s, r.message))
        write_json(out / "study.json", {**head, "stages": listing,
                                        "wall_time_s": time.monotonic() - t0})
    return study_outcome(listing)


def _single(scen: Scenario) -> Scenario:
    import copy
    s = copy.copy(scen)
    s.campaign = None
    return s


def _save_outputs(rd: RunDir, res: dict):
    arrays, plain = {}, {}
    for k, v in res.items():
        if k == "tables":
            for t, a in v.items():
                arrays[f"tables/{t}"] = np.asarray(a)
        elif isinstance(v, np.ndarray):
            arrays[k] = v
        else:
            plain[k] = v
    if arrays:
        import os
        tmp = rd.path / f"outputs.npz.tmp{os.getpid()}.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, rd.path / "outputs.npz")
    try:
        write_json(rd.path / "outputs.json", plain)
    except TypeError:
        write_json(rd.path / "outputs.json", {k: repr(v) for k, v in plain.items()})


def _load_outputs(rd: RunDir) -> dict:
    import json
    out = {}
    p = rd.path / "outputs.json"
    if p.is_file():
        out.update(json.loads(p.read_text()))
    z = rd.path / "outputs.npz"
    if z.is_file():
        with np.load(z) as f:
            for k in f.files:
                if k.startswith("tables/"):
                    out.setdefault("tables", {})[k[7:]] = f[k]
                else:
                    out[k] = f[k]
    if "tables" not in out:
        best = rd.path / "best_command.h5"
        if best.is_file():
            import h5py
            with h5py.File(best) as f:
                out["tables"] = {k: f["tables"][k][()] for k in f["tables"]}
    return out
