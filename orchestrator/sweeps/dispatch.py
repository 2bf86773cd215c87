"""Run the variants of a sweep on Dask: an embedded LocalCluster, or an existing cluster.

FMU instances and the compiled engine hold native state and cannot be
pickled, so a task carries plain data only (scenario path, the ``--set``
layers, the variant's id and values, the output directory) and
:func:`run_variant` builds the System on the worker. A worker process runs
many variants: the engine library and each FMU's unzipped binaries are loaded
once per process (``orchestrator.units.fmi_cs.extracted_dir`` caches them;
:class:`WarmUp`, a worker plugin, does it when the worker starts), the
built-in FMUs are built once into the shared build directory before any task
is sent (loading the scenario builds them).

Faults:

* a variant that fails (scenario problem of that variant, FMU error, a
  block raising) returns ``status: failed`` with its message; the others go
  on; :func:`run_sweep` returns the count.
* a worker that dies while running a variant (``os._exit``, SIGSEGV in an
  FMU) makes Dask run that variant once more on another worker
  (``distributed.scheduler.allowed-failures = 1``); if that one dies too the
  variant is recorded failed with the last lines of its ``variant.log``
  (what the dead worker wrote). The nanny starts a new worker.
* Ctrl-C (KeyboardInterrupt) cancels every variant not finished, writes
  ``sweep.json`` with the finished ones and re-raises; ``cosim run --resume
  OUT`` runs the rest. A variant interrupted mid-way resumes from its last
  finished trial (its run directory is an ordinary one).
* finished (``done``) variants are never run again: neither on resume nor
  when Dask retries a task (the worker checks ``variant.json`` first).
"""
from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from ..campaigns.rundir import write_json
from .expand import Sweep
from .results import SweepRecord, variant_dir, variant_metrics

#: lines of a dead worker's variant.log quoted in the failure message
LOG_TAIL = 12


def run_variant(scenario_file: str, layers: list, vid: str, values: dict, out: str) -> dict:
    """Run one variant into ``OUT/variants/<id>/`` (on a worker; plain data in and out).

    Parameters
    ----------
    scenario_file : str
        The scenario (absolute path, readable on the worker).
    layers : list of [origin, mapping]
        The ``--set`` overrides of the sweep (``Scenario.overrides``).
    vid : str
        The variant's id.
    values : dict
        Key path -> value of this variant.
    out : str
        The sweep's run directory.

    Returns
    -------
    dict
        ``id``, ``status`` (``done`` / ``failed``), ``message``, ``metrics``,
        ``curves``, ``arrays``, ``wall_time_s``, ``cpu_time_s`` (this process's CPU time:
        against the wall time it shows how much a loaded machine slowed the variant),
        ``worker``, ``started_at`` / ``ended_at`` (epoch s); also written to
        ``variant.json`` (sweep.json keeps the keys of ``results._RESULT_KEYS``).
    """
    from ..campaigns.campaign import run_study
    from ..campaigns.progress import Progress
    from ..checks.validate import load_scenario
    from ..scenario.types import ScenarioError
    from ..units.protocol import UnitError
    vdir = variant_dir(Path(out), vid)
    vdir.mkdir(parents=True, exist_ok=True)
    state_file = vdir / "variant.json"
    if state_file.is_file():
        import json
        state = json.loads(state_file.read_text())
        if state.get("status") == "done":
            return state                             # never recomputed
    t0, cpu0, started_at = time.monotonic(), time.process_time(), time.time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    with open(vdir / "variant.log", "a", buffering=1) as log:
        log.write(f"{time.strftime('%H:%M:%S')} variant {vid} on {worker}: {values}\n")
        resume = (vdir / "manifest.json").is_file() or (vdir / "study.json").is_file()
        try:
            scen = load_scenario(scenario_file, overrides=list(layers) +
                                 [(f"sweep variant {vid}", values)])
            status, message = run_study(scen, vdir, resume=resume,
                                        progress=Progress(stream=log))
        except (ScenarioError, UnitError) as e:
            status, message = "failed", str(e)
        except Exception as e:  # noqa: BLE001 - any failure of one variant fails it alone
            log.write(traceback.format_exc())
            status, message = "failed", f"{type(e).__name__}: {e}"
        log.write(f"{time.strftime('%H:%M:%S')} variant {vid}: {status} {message}\n")
    res = {"id": vid, "values": values, "status": "done" if status == "ok" else "failed",
           "message": message, "wall_time_s": time.monotonic() - t0,
           "cpu_time_s": time.process_time() - cpu0, "worker": worker,
           # epoch s, comparable between the processes of one machine: when this worker
           # was busy with the variant (bench/bench_sweep.py splits the rest of a
           # worker's time into its start, dispatch gaps and idle tail)
           "started_at": started_at, "ended_at": time.time(),
           **variant_metrics(vdir)}
    write_json(state_file, res)
    return res


def log_tail(out: Path, vid: str, n: int = LOG_TAIL) -> str:
    """The last ``n`` lines of a variant's log and of its units' logs."""
    vdir = variant_dir(out, vid)
    parts = []
    for p in [vdir / "variant.log", *sorted(vdir.glob("**/logs/*"))]:
        if p.is_file():
            lines = p.read_text(errors="replace").splitlines()[-n:]
            if lines:
                parts.append(f"  {p.relative_to(vdir)}:\n" + "\n".join("    " + s for s in lines))
    return "\n".join(parts) if parts else "  (the variant wrote no log)"


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:                                  # distributed missing: sweeps unavailable
    WorkerPlugin = object


class WarmUp(WorkerPlugin):
    """Load the compiled engine and unzip the scenario's FMUs once per worker process."""

    name = "ilc-cosim-warm-up"

    def __init__(self, fmu_files: list[str], studies: bool = False):
        self.fmu_files = list(fmu_files)
        self.studies = studies

    def setup(self, worker=None):
        from ..campaigns import campaign  # noqa: F401 - imported once, here
        from ..running import engine
        from ..scenario import registry
        from ..units.fmi_cs import extracted_dir
        # the built-in blocks; with studies, every study module too (scipy, control:
        # seconds, which the first variant on this worker would otherwise pay)
        registry.discover(studies=self.studies)
        engine._load()
        for f in self.fmu_files:
            if Path(f).is_file():
                extracted_dir(Path(f))


def fmu_files(scenario) -> list[str]:
    """The FMU archives every stage of a scenario uses (built-ins are built here if needed)."""
    files = []
    scens = [st.scenario for st in scenario.stages if st.scenario is not None] or [scenario]
    for s in scens:
        for u in s.units.values():
            if u.builtin:
                from fmus.build import builtin_fmu
                files.append(str(builtin_fmu(u.builtin, u.fmi_version)))
            elif u.fmu:
                files.append(str(u.fmu))
    return sorted(set(files))


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: counts, wall time (s) and the record (sweep.json)."""

    n_variants: int
    n_done: int
    n_failed: int
    #: from the call to the last result, s (cluster start included)
    wall_time_s: float
    record: SweepRecord
    #: starting (or connecting to) the cluster and warming its workers, s
    start_s: float = 0.0


#: what a forkserver imports once, before it forks the workers: Dask's own list
#: (distributed.utils.get_mp_context) and what WarmUp imports on a worker (the engine,
#: the campaign code, every study module: about 5 CPU-s per spawned worker on this
#: machine, 1 s of it ``import distributed``)
FORKSERVER_PRELOAD = ["distributed", "dask", "numpy", "scipy", "fmpy",
                      "orchestrator.sweeps.preload"]


def _forkserver_preload() -> None:
    """With ``distributed.worker.multiprocessing-method: forkserver`` (Dask's config key;
    ``DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD=forkserver``), let the forkserver
    import :data:`FORKSERVER_PRELOAD` once, so every worker starts as a fork with them
    loaded instead of a fresh interpreter importing them (spawn, Dask's default)."""
    import dask
    if dask.config.get("distributed.worker.multiprocessing-method") != "forkserver":
        return
    import multiprocessing
    from distributed.utils import get_mp_context
    get_mp_context()                 # Dask sets its preload list once; ours replaces it
    multiprocessing.get_context("forkserver").set_forkserver_preload(FORKSERVER_PRELOAD)


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A Dask client: of an existing scheduler, or of an embedded LocalCluster.

    The LocalCluster runs ``workers`` worker processes (default: the CPU
    count), one thread each (the FMUs and the engine are not shared between
    threads), no dashboard. A task whose worker dies is retried once
    (``allowed-failures: 1``); on an existing cluster that is its scheduler's
    setting. Its workers are spawned (Dask's default); with Dask's
    ``distributed.worker.multiprocessing-method: forkserver`` they are forked
    from a server that imported the orchestrator once (:func:`_forkserver_preload`).
    """
    import dask
    from distributed import Client, LocalCluster
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.worker.daemon": False}):
        if scheduler:
            client = Client(scheduler)
            try:
                yield client
            finally:
                client.close()
            return
        _forkserver_preload()
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


class EarlyCluster:
    """A Dask cluster started in a background thread, so that it starts while the
    parent process loads and checks the scenario (seconds for the humanoid: the
    FMUs are instantiated once in the check) instead of after.

    Its workers import the engine and the campaign code as soon as they are up
    (:class:`WarmUp` without FMUs); :func:`run_sweep` and
    :func:`orchestrator.sweeps.stages.run_study_concurrent` then add the
    scenario's FMUs. :meth:`client` waits for the start (and raises what it
    raised: an unreachable ``scheduler`` is an ``OSError``); :meth:`close`
    closes what was started (also when the scenario turned out to be bad).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None):
        import threading
        self.workers, self.scheduler = workers, scheduler
        self._stack = contextlib.ExitStack()
        self._client = None
        self._error: BaseException | None = None
        self.t0 = time.monotonic()
        self._thread = threading.Thread(target=self._start, name="cosim-cluster-start",
                                        daemon=True)
        self._thread.start()

    def _start(self):
        try:
            client = self._stack.enter_context(dask_client(self.workers, self.scheduler))
            client.register_plugin(WarmUp([], studies=True))
            self._client = client
        except BaseException as e:  # noqa: BLE001 - re-raised in the caller's thread
            self._error = e

    def client(self):
        """The started client (waits for the start)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._client

    def close(self) -> None:
        self._thread.join()
        self._stack.close()


def run_sweep(scenario, sweep: Sweep, out, *, workers: int | None = None,
              scheduler: str | None = None, quiet: bool = False, stream=None,
              cluster: EarlyCluster | None = None) -> SweepOutcome:
    """Run every unfinished variant of ``sweep`` on Dask into ``out``.

    Parameters
    ----------
    scenario : Scenario
        The base scenario (``load_sweep``); its file and ``overrides`` go to the workers.
    sweep : Sweep
        Its variants.
    out : Path
        The sweep's run directory; variants already ``done`` there are kept.
    workers : int, optional
        LocalCluster size (default: CPU count). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``).
    quiet : bool
        No progress bar and status lines.
    cluster : EarlyCluster, optional
        A cluster started before (while the scenario was loaded): used instead
        of starting one, and left open (its owner closes it). ``start_s`` is
        then the time still waited for it here.

    Returns
    -------
    SweepOutcome

    Raises
    ------
    KeyboardInterrupt
        After cancelling the unfinished variants and writing sweep.json.
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker
    from tqdm import tqdm
    out = Path(out)
    stream = stream or sys.stderr
    record = SweepRecord(out, scenario, sweep)
    todo = record.unfinished()
    record.write()
    t0 = time.monotonic()
    files = fmu_files(scenario)
    bar = tqdm(total=len(sweep.variants), initial=len(sweep.variants) - len(todo),
               unit="variant", disable=quiet, file=stream, dynamic_ncols=True)
    start_s = 0.0
    try:
        if todo:
            with (contextlib.nullcontext(cluster.client()) if cluster is not None
                  else dask_client(workers, scheduler)) as client:
                client.register_plugin(WarmUp(files))
                start_s = time.monotonic() - t0
                futures = {}
                for v in todo:
                    f = client.submit(run_variant, str(scenario.path), scenario.overrides, v.id,
                                      v.values, str(out.resolve()), key=f"variant-{v.id}",
                                      pure=False)
                    futures[f.key] = (f, v)
                try:
                    for f in as_completed([f for f, _ in futures.values()]):
                        v = futures[f.key][1]
                        try:
                            res = f.result()
                        except KilledWorker as e:
                            res = {"id": v.id, "status": "failed",
                                   "message": f"the worker running it died, twice (one retry): "
                                              f"{e}\n  last log lines:\n{log_tail(out, v.id)}"}
                        except Exception as e:  # noqa: BLE001 - one variant, recorded failed
                            res = {"id": v.id, "status": "failed",
                                   "message": f"{type(e).__name__}: {e}"}
                        record.update(res)
                        bar.update(1)
                        if not quiet:
                            bar.write(_status_line(v, res), file=stream)
                except KeyboardInterrupt:
                    client.cancel([f for f, _ in futures.values()], force=True)
                    record.refresh()             # finished on a worker, result not yet here
                    record.write()
                    raise
    finally:
        bar.close()
    record.write()
    c = record.counts()
    return SweepOutcome(len(sweep.variants), c["done"], c["failed"], time.monotonic() - t0,
                        record, start_s)


def _status_line(v, res: dict) -> str:
    vals = ", ".join(f"{k.rsplit('.', 1)[-1]}={_fmt(x)}" for k, x in v.values.items())
    m = res.get("metrics") or {}
    best = next((m[k] for k in m if k.endswith("best_error") and m[k] is not None), None)
    tail = f", best error {best:.4g}" if best is not None else ""
    if res["status"] == "done":
        return f"variant {v.id} ({vals}): done{tail}"
    return f"variant {v.id} ({vals}): FAILED: {res['message'].splitlines()[0]}"


def _fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)
