"""Run a study's independent stages at the same time, on Dask (``cosim run --workers N``).

The stages form a graph (:mod:`orchestrator.campaigns.stage_graph`: what
each reads through ``tables_from``, ``models_from``, ``reference_from``,
...). A stage is sent to a worker as soon as every stage it depends on has
finished; stages that do not depend on each other (the humanoid study's two
campaigns, its gamma sweep and noise-floor stage) run at once, each on its
own worker process. A stage on a worker is exactly
:func:`orchestrator.campaigns.campaign.run_stage`, the function the
sequential study runs, given the same scenario (sent pickled, once) and the
outputs of the stages it depends on (Dask moves them from the worker that
made them, pickled: arrays arrive bit for bit), so its results equal the
sequential run's.

A stage whose kind has parts (``compare_laws``: one campaign per law) is
split into nodes (:func:`orchestrator.campaigns.stage_graph.node_graph`):
each part is sent on its own once the stages its stage reads are done (the
identified models are computed once and passed as data), and the stage
itself (the table and figure) after all its parts, given their results.

Faults and interruption, as in a sequential study:

* a stage that fails (its message, ``failed`` in ``study.json``): the
  stages that depend on it are skipped and named, the others still run; the
  study fails (``cosim run`` exit 1). A stage whose worker dies is retried
  once (``allowed-failures: 1``), then failed with the last lines of its
  ``stage.log``.
* an exception that escapes the stage (in a sequential study it leaves
  :func:`~orchestrator.campaigns.campaign.run_study`: a bad parameter found
  while the stage builds its system, a ``ScenarioError`` of a block's
  settings, a bug) fails that stage as above and is raised again in the
  parent once the other stages are done, so ``cosim run`` gives it the exit
  code and message it gives without ``--workers`` (exit 2 for bad input).
* Ctrl-C cancels the running stages and keeps the finished ones
  (``study.json`` lists them); ``cosim run --resume OUT`` runs the rest
  (an interrupted campaign continues from its last finished trial).

A stage's own progress goes to ``OUT/<stage>/stage.log``; the parent prints
one line when a stage is sent to the cluster (it runs when a worker is free)
and one when it ends, with its own wall time.
"""
from __future__ import annotations

import time
from pathlib import Path

from ..campaigns.campaign import (_load_outputs, run_stage, stage_done, stage_entry,
                                  study_head, study_outcome)
from ..campaigns.progress import Progress
from ..campaigns.rundir import RunDir, write_json
from ..campaigns.stage_graph import ancestors, node_graph, part_node, stage_graph, stage_parts
from .dispatch import WarmUp, dask_client, fmu_files

#: lines of a dead worker's stage.log quoted in the failure message
LOG_TAIL = 12


def stage_task(scenario, name: str, out: str, resume: bool, deps: dict, part: str | None = None,
               parts: dict | None = None) -> dict:
    """Run stage ``name`` of ``scenario`` into ``out/<name>/`` (on a worker).

    Parameters
    ----------
    scenario : Scenario
        The study (as loaded by the parent, pickled).
    deps : dict
        Stage name -> ``{"outputs": ...}`` of every stage it depends on
        (Dask futures, resolved to their results on this worker).
    part : str, optional
        Run only this part of the stage (its log: ``out/<name>/stage.<part>.log``).
    parts : dict, optional
        Part name -> what :func:`stage_task` returned for it: the stage joins them.

    Returns
    -------
    dict
        ``status`` (ok / failed), ``message``, ``outputs``, ``wall_time_s``; and
        ``raised``, the exception, when one escaped ``run_stage``.
    """
    import importlib
    import traceback
    from ..scenario import registry
    for m in scenario.modules:                   # the scenario's own blocks and stages
        importlib.import_module(m)
    st = next(s for s in scenario.stages if s.name == name)
    if st.kind not in ("campaign", "trial"):
        registry.lookup(registry.STAGES, st.kind)
    sdir = Path(out) / name
    sdir.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    what = name if part is None else part_node(name, part)
    with open(sdir / ("stage.log" if part is None else f"stage.{part}.log"), "a", buffering=1) as log:
        log.write(f"{time.strftime('%H:%M:%S')} stage {what} ({st.kind})\n")
        try:
            r = run_stage(st, Path(out), {d: v["outputs"] for d, v in deps.items()},
                          resume=resume, progress=Progress(stream=log), part=part,
                          part_results=parts)
            res = {"status": r.status, "message": r.message, "outputs": r.outputs,
                   "wall_time_s": r.wall_time_s}
        except Exception as e:  # noqa: BLE001 - sent to the parent, which raises it
            # what escapes run_stage (bad input found while the stage builds its system, a
            # bug) goes to the parent as the exception itself (returned, not raised: the
            # worker would log it as a Dask compute error): it fails this stage alone
            # there, and is raised once the others are done, so that `cosim run` maps it
            # to its exit code as it does without --workers
            tb = traceback.format_exc()
            log.write(tb)
            e.add_note(f"raised on a Dask worker in stage '{name}':\n{tb.rstrip()}")
            res = {"status": "failed", "message": f"{type(e).__name__}: {e}", "outputs": {},
                   "wall_time_s": time.monotonic() - t0, "raised": e}
        log.write(f"{time.strftime('%H:%M:%S')} stage {what}: {res['status']} {res['message']}\n")
    return res


def _log_tail(out: Path, name: str, n: int = LOG_TAIL, part: str | None = None) -> str:
    p = out / name / ("stage.log" if part is None else f"stage.{part}.log")
    if not p.is_file():
        return "  (the stage wrote no log)"
    return "\n".join("    " + s for s in p.read_text(errors="replace").splitlines()[-n:])


def run_study_concurrent(scenario, out, *, resume: bool = False, workers: int | None = None,
                         scheduler: str | None = None,
                         progress: Progress | None = None,
                         cluster=None) -> tuple[str, str]:
    """Run the stages of ``scenario`` into ``out``, independent ones at the same time.

    Parameters
    ----------
    scenario : Scenario
        With ``stages:`` (without, it is one campaign: run it with
        :func:`orchestrator.campaigns.campaign.run_study`).
    out : Path
        The study directory.
    resume : bool
        Keep the stages finished there; run the others.
    workers : int, optional
        Worker processes of the embedded LocalCluster (default: CPU count).
    scheduler : str, optional
        Address of an existing Dask scheduler instead.
    progress : Progress, optional
        Where the stage start/end lines go.
    cluster : orchestrator.sweeps.dispatch.EarlyCluster, optional
        A cluster started while the scenario was loaded (left open).

    Returns
    -------
    status, message : str
        As :func:`orchestrator.campaigns.campaign.run_study`.

    Raises
    ------
    KeyboardInterrupt
        After cancelling the running stages and writing ``study.json``.
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    progress = progress or Progress(quiet=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    graph = stage_graph(scenario)
    stages = {st.name: st for st in scenario.stages}
    order = list(stages)
    nodes = node_graph(scenario)                 # the stages and their parts, study order
    part_of = {part_node(st.name, p): (st.name, p) for st in scenario.stages
               for p in stage_parts(st)}
    part_done: dict[str, object] = {}            # part node -> its result (a future or a dict)
    head = study_head(scenario)
    t0 = time.monotonic()
    if not (resume and (out / "study.json").is_file()):
        write_json(out / "study.json", {**head, "stages": [], "wall_time_s": 0.0})
    entries: dict[str, dict] = {}
    loaded = {}
    for name in order:
        if resume and stage_done(RunDir(out / name)):
            loaded[name] = _load_outputs(RunDir(out / name))
            entries[name] = stage_entry(stages[name], "done", graph)

    def write():
        write_json(out / "study.json", {**head, "stages": [entries[n] for n in order
                                                          if n in entries],
                                        "wall_time_s": time.monotonic() - t0})

    files = fmu_files(scenario)                  # builds the built-in FMUs once, here
    import contextlib
    with (contextlib.nullcontext(cluster.client()) if cluster is not None
          else dask_client(workers, scheduler)) as client:
        client.register_plugin(WarmUp(files))
        scen_f = client.scatter([scenario], hash=False)[0]
        results = {n: client.scatter([{"outputs": v}], hash=False)[0] for n, v in loaded.items()}
        running: dict[str, object] = {}
        failed: dict[str, str] = {}              # stage -> the failed stage behind it
        raised: list[BaseException] = []         # what escaped a stage's run_stage
        ac = as_completed()

        def ready(name):
            return all(d in entries and entries[d]["status"] in ("ok", "done")
                       for d in graph[name])

        def dispatch():
            for node in nodes:
                if node in part_of:               # a part: when its stage's reads are done
                    name, part = part_of[node]
                    if (name in entries or node in running or node in part_done
                            or not ready(name)):
                        continue
                    f = client.submit(stage_task, scen_f, name, str(out.resolve()), resume,
                                      {d: results[d] for d in ancestors(graph, name)},
                                      part, key=f"stage-{node}", pure=False)
                    running[node] = f
                    ac.add(f)
                    progress.message(f"stage {order.index(name) + 1}/{len(order)} {name}, "
                                     f"part {part}: sent to the cluster")
                    continue
                name = node
                if name in entries or name in running:
                    continue
                deps = ancestors(graph, name)
                bad = next((d for d in deps if d in failed), None)
                if bad is not None:
                    failed[name] = failed[bad]
                    entries[name] = stage_entry(stages[name], "skipped", graph, message=(
                        f"depends on stage '{failed[bad]}', which failed"))
                    progress.message(f"stage {name}: skipped (depends on '{failed[bad]}', "
                                     f"which failed)")
                elif ready(name) and all(p in part_done for p in nodes[name] if p in part_of):
                    mine = {part_of[p][1]: part_done[p] for p in nodes[name] if p in part_of}
                    f = client.submit(stage_task, scen_f, name, str(out.resolve()), resume,
                                      {d: results[d] for d in deps}, None, mine or None,
                                      key=f"stage-{name}", pure=False)
                    running[name] = f
                    ac.add(f)
                    progress.message(f"stage {order.index(name) + 1}/{len(order)} {name} "
                                     f"({stages[name].kind}): sent to the cluster "
                                     f"(its stages before it are done)")

        try:
            dispatch()
            write()
            for f in ac:
                node = next(n for n, g in running.items() if g.key == f.key)
                name, part = part_of.get(node, (node, None))
                try:
                    res = f.result()
                except KilledWorker as e:
                    res = {"status": "failed", "wall_time_s": None, "outputs": {},
                           "message": f"the worker running it died, twice (one retry): {e}\n"
                                      f"  last log lines:\n{_log_tail(out, name, part=part)}"}
                except Exception as e:  # noqa: BLE001 - one stage, recorded failed
                    res = {"status": "failed", "wall_time_s": None, "outputs": {},
                           "message": f"{type(e).__name__}: {e}"}
                if "raised" in res:
                    raised.append(res.pop("raised"))
                del running[node]
                if part is not None:              # its stage joins it (and fails if it failed)
                    part_done[node] = f if res["status"] == "ok" else res
                    progress.message(f"stage {name}, part {part}: " + (
                        f"done in {res['wall_time_s']:.1f} s" if res["status"] == "ok"
                        else f"FAILED: {res['message'].splitlines()[0]}"))
                    dispatch()
                    continue
                if res["status"] == "ok":
                    results[name] = f
                    progress.message(f"stage {name}: done in {res['wall_time_s']:.1f} s")
                else:
                    failed[name] = name
                    progress.message(f"stage {name}: FAILED: {res['message'].splitlines()[0]}")
                entries[name] = stage_entry(stages[name], res["status"], graph,
                                            res["wall_time_s"], res["message"])
                dispatch()
                write()
        except KeyboardInterrupt:
            client.cancel(list(running.values()), force=True)
            write()
            raise
    write()
    if raised:
        # as run_study, where it leaves the study: `cosim run` maps it (a bad parameter
        # found while a stage built its system: exit 2 with its message)
        raise raised[0]
    return study_outcome([entries[n] for n in order])
