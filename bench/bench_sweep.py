"""Sweep throughput on Dask: the same 8 humanoid variants with 1 and with 2 workers.

The variants are ``scenarios/humanoid_wear_montecarlo.yaml`` shortened by
overrides (the same mechanism as ``cosim run --set``): ``duration_s``
(default 10 s trials), ``campaign.max_trials`` (default 2), two wear levels
(K_theta x 0.2 / 0.35) x 4 noise seeds. Each variant is a whole
humanoid_wear study (choreography, nominal trial, wear campaign, report) on
37 joints (the report's zoomed figure window is moved into the shorter
trial). Printed, from this one run:

* speedup = wall(1 worker) / wall(2 workers), with and without starting the
  cluster (target >= 1.7x on 2 cores);
* per-variant overhead = (workers x wall - sum of the variants' own wall
  times) / variants, i.e. dispatch, result handling, worker start and idle
  workers, against the mean variant wall time measured inside the worker;
* that overhead split by each worker's timeline (the variants' start and
  end times, :func:`timeline`): dispatch + worker start (the issue's
  quantity, target < 5 %: the time until a worker's first variant, and the
  gaps between its variants), the idle tail (a worker done while the other
  still runs its last variant: 8 variants do not divide evenly in time), and
  what follows the last variant (its result, sweep.json, the cluster close);
* whether both runs gave bit-identical results (every trial dataset).

Each worker count is run twice: "after load" starts the cluster inside
``run_sweep`` once the scenario is loaded (the measure of before
2026-12-17 08:00); "as cosim run" starts it while the scenario loads
(``EarlyCluster``, what ``cosim run`` does now) and times from before the
load to the end, minus the load's own time measured alone just before, so
the overhead is what the sweep costs beyond loading the scenario once (a
cluster start the load hides costs nothing; a slower load while the workers
start counts as overhead).

    OPENBLAS_NUM_THREADS=1 python bench/bench_sweep.py            # ~5-10 min on 2 idle cores
    python bench/bench_sweep.py --duration 5 --trials 1            # quicker, less representative
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.sweeps.dispatch import EarlyCluster, run_sweep  # noqa: E402
from orchestrator.sweeps.expand import load_sweep  # noqa: E402

SCENARIO = ROOT / "scenarios" / "humanoid_wear_montecarlo.yaml"
WEAR = "stages.wear.overrides.units.valve.parameters.K_theta.scale"


def datasets(run_dir: Path) -> dict:
    out = {}
    for f in sorted(run_dir.glob("**/trials/trial_*.h5")):
        with h5py.File(f) as h:
            h.visititems(lambda n, o: out.__setitem__(f"{f.relative_to(run_dir)}/{n}", o[()])
                         if isinstance(o, h5py.Dataset) else None)
    return out


def identical(a: Path, b: Path) -> bool:
    da, db = datasets(a), datasets(b)
    return da.keys() == db.keys() and all(np.array_equal(da[k], db[k]) for k in da)


def record_cost(record, out: Path, n: int = 1000) -> dict:
    """Size and rewrite time of sweep.json + sweep.csv for ``n`` variants like the measured ones."""
    import copy
    from orchestrator.sweeps.expand import Sweep, Variant
    real = list(record.entries.values())
    fake = copy.copy(record)
    fake.out = out
    fake.entries = {}
    variants = []
    for i in range(n):
        e = dict(real[i % len(real)], id=f"{i:012x}")
        fake.entries[e["id"]] = e
        variants.append(Variant(e["id"], e["values"]))
    fake.sweep = Sweep(record.sweep.axes, variants)
    t0 = time.perf_counter()
    fake.write()
    dt = time.perf_counter() - t0
    vdir = record.out / "variants" / real[0]["id"]
    size = sum(f.stat().st_size for f in vdir.rglob("*") if f.is_file())
    return {"write_s": dt, "json_mb": (out / "sweep.json").stat().st_size / 1e6,
            "variant_mb": size / 1e6}


def timeline(out: Path, t_start: float, t_end: float, workers: int, skip_s: float = 0.0) -> dict:
    """Where each worker's time went, from the variants' ``started_at`` / ``ended_at``
    (epoch s, in their variant.json), summed over the workers, s.

    ``t_start`` / ``t_end``: the sweep's start and end (epoch s); ``skip_s``: time at the
    start that is not the sweep's (the scenario load, "as cosim run"). Per worker
    (process): ``start`` from the sweep's start to its first variant (cluster start,
    the worker's imports and WarmUp, the first dispatch), ``gaps`` between the end
    of one of its variants and the start of the next (result handling, dispatch),
    ``busy`` in variants (as the timestamps give it: a little more than their own
    ``wall_time_s``, which ends before variant.json is written), ``tail`` from
    its last variant's end to the last variant's end on any worker (idle: 8
    variants do not divide evenly in time), ``close`` from then to the sweep's end
    (the last result's way back, sweep.json, the cluster's close). A worker that
    got no variant counts its whole time as ``tail``. The five add up to
    ``workers`` x (t_end - t_start - skip_s).
    """
    by_worker: dict = {}
    for f in sorted(out.glob("variants/*/variant.json")):
        e = json.loads(f.read_text())
        by_worker.setdefault(e["worker"], []).append((e["started_at"], e["ended_at"]))
    t0 = t_start + skip_s
    t_last = max(b for runs in by_worker.values() for _, b in runs)
    tot = {"start": 0.0, "gaps": 0.0, "busy": 0.0, "tail": 0.0, "close": 0.0}
    for runs in by_worker.values():
        runs.sort()
        tot["start"] += runs[0][0] - t0
        tot["gaps"] += sum(b[0] - a[1] for a, b in zip(runs, runs[1:]))
        tot["busy"] += sum(b - a for a, b in runs)
        tot["tail"] += t_last - runs[-1][1]
        tot["close"] += t_end - t_last
    idle = max(0, workers - len(by_worker))
    tot["tail"] += idle * (t_end - t0)
    tot["n_workers_used"] = len(by_worker)
    return tot


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="trial length, s")
    ap.add_argument("--trials", type=int, default=2, help="campaign.max_trials")
    ap.add_argument("--seeds", type=int, default=4, help="seeds per wear level (2 levels)")
    ap.add_argument("--out", type=Path, help="keep the run directories here")
    ap.add_argument("--mp-method", choices=["spawn", "forkserver"], default="spawn",
                    help="how the workers start (Dask's distributed.worker."
                         "multiprocessing-method; forkserver: forked from a server that "
                         "imported the orchestrator once, its first start included in the "
                         "first row only)")
    a = ap.parse_args(argv)
    import dask
    with dask.config.set({"distributed.worker.multiprocessing-method": a.mp_method}):
        return _main(a)


def _main(a) -> int:
    overrides = {"duration_s": a.duration, "campaign.max_trials": a.trials,
                 "sweep.grid": {WEAR: [0.2, 0.35]}, "sweep.seeds": a.seeds,
                 # the report's zoomed Fig. 7 window (10-16 s) must lie inside the trial
                 "stages.report.settings.fig7_window": [0.2 * a.duration, 0.8 * a.duration]}
    scen, sweep = load_sweep(SCENARIO, overrides)
    n = len(sweep.variants)
    base = a.out or Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    print(f"{n} variants of {SCENARIO.name} ({a.duration:g} s trials, max_trials {a.trials}); "
          f"load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{os.cpu_count()} CPUs; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
          f"workers started by {a.mp_method}")
    rows = {}
    for w, mode in ((1, "after load"), (2, "after load"), (1, "as cosim run"),
                    (2, "as cosim run")):
        out = base / (f"workers_{w}" if mode == "after load" else f"early_workers_{w}")
        if mode == "after load":
            t_start = time.time()
            r = run_sweep(scen, sweep, out, workers=w, quiet=True)
            t_end = time.time()
            load_s = 0.0
        else:
            t = time.monotonic()
            load_sweep(SCENARIO, overrides)           # the load alone (warm, as the one below)
            load_s = time.monotonic() - t
            t0, t_start = time.monotonic(), time.time()
            early = EarlyCluster(w)
            try:
                scen, sweep = load_sweep(SCENARIO, overrides)
                r = run_sweep(scen, sweep, out, quiet=True, cluster=early)
            finally:
                early.close()
            t_end = time.time()
            # from before the load to the end, less the load alone: what the sweep adds
            r.wall_time_s = time.monotonic() - t0 - load_s
        tl = timeline(out, t_start, t_end, w, skip_s=load_s)
        own = [e["wall_time_s"] for e in r.record.entries.values()]
        cpu = [e["cpu_time_s"] for e in r.record.entries.values()]
        if r.n_failed:
            print(f"{r.n_failed} variants failed:", [e["message"][:200] for e in
                                                     r.record.entries.values()
                                                     if e["status"] == "failed"])
            return 1
        rows[(w, mode)] = {"mode": mode, "workers": w, "load_alone": load_s,
                   "wall": r.wall_time_s, "start": r.start_s, "own_sum": sum(own),
                   "own_mean": float(np.mean(own)), "own_min": min(own), "own_max": max(own),
                   "overhead": (w * r.wall_time_s - sum(own)) / n,
                   "overhead_no_start": (w * (r.wall_time_s - r.start_s) - sum(own)) / n,
                   "cpu_mean": float(np.mean(cpu)), "load": os.getloadavg()[0],
                   # the issue's quantity: the workers' start + the gaps between their
                   # variants (dispatch, results); per variant, s
                   "dispatch_start": (tl["start"] + tl["gaps"]) / n,
                   "worker_start": tl["start"] / n, "dispatch_gaps": tl["gaps"] / n,
                   "idle_tail": tl["tail"] / n, "close": tl["close"] / n,
                   # the variants' timestamps span a little more than their own wall time
                   "bookkeeping": (tl["busy"] - sum(own)) / n, "timeline": tl}
        x = rows[(w, mode)]
        print(f"[{mode}] workers {w}: wall {x['wall']:.1f} s ("
              + (f"cluster start + warm-up {x['start']:.1f} s" if mode == "after load" else
                 f"less the load alone {load_s:.1f} s; still waited for the cluster "
                 f"{x['start']:.1f} s") + "); "
              f"variant own wall mean {x['own_mean']:.1f} s (min {x['own_min']:.1f}, max "
              f"{x['own_max']:.1f}); overhead per variant {x['overhead']:.2f} s = "
              f"{100 * x['overhead'] / x['own_mean']:.1f} % (without the cluster start "
              f"{x['overhead_no_start']:.2f} s = {100 * x['overhead_no_start'] / x['own_mean']:.1f} %);"
              f" variant CPU mean {x['cpu_mean']:.1f} s (own wall / CPU "
              f"{x['own_mean'] / x['cpu_mean']:.2f}: 1.0 on idle cores); workers busy "
              f"{100 * x['own_sum'] / (w * x['wall']):.1f} % of the wall time; load average now "
              f"{x['load']:.2f}")
        pc = 100 / x["own_mean"]
        print(f"[{mode}] workers {w}: per variant, of the overhead {x['overhead']:.2f} s: "
              f"dispatch + worker start {x['dispatch_start']:.2f} s = "
              f"{pc * x['dispatch_start']:.1f} % (worker start {x['worker_start']:.2f} s, "
              f"gaps between a worker's variants {x['dispatch_gaps']:.2f} s); idle tail "
              f"(a worker done, waiting for the last variant) {x['idle_tail']:.2f} s = "
              f"{pc * x['idle_tail']:.1f} %; after the last variant (its result, sweep.json, "
              f"cluster close) {x['close']:.2f} s = {pc * x['close']:.1f} %; variant "
              f"bookkeeping outside its own wall time {x['bookkeeping']:.2f} s")
    for mode in ("after load", "as cosim run"):
        s1, s2 = rows[(1, mode)], rows[(2, mode)]
        print(f"[{mode}] speedup 2 workers / 1 worker: {s1['wall'] / s2['wall']:.2f}x (target "
              f">= 1.7x); without the cluster start "
              f"{(s1['wall'] - s1['start']) / (s2['wall'] - s2['start']):.2f}x")
        print(f"[{mode}] per-variant overhead, 2 workers: "
              f"{100 * s2['overhead'] / s2['own_mean']:.1f} % of a variant's wall time "
              f"(all of it: start, dispatch, idle tail, close)")
        print(f"[{mode}] per-variant dispatch + worker start, 2 workers: "
              f"{100 * s2['dispatch_start'] / s2['own_mean']:.1f} % of a variant's wall time "
              f"(target < 5 %); idle tail {100 * s2['idle_tail'] / s2['own_mean']:.1f} %, "
              f"after the last variant {100 * s2['close'] / s2['own_mean']:.1f} %")
    rec = record_cost(r.record, base / "record_1000")
    print(f"client side at 1,000 variants like these: sweep.json {rec['json_mb']:.2f} MB + csv, "
          f"one rewrite {1e3 * rec['write_s']:.0f} ms (done at most every max(1 s, 10 x that)); "
          f"a variant's run directory {rec['variant_mb']:.1f} MB")
    same = identical(base / "workers_1" / "variants", base / "workers_2" / "variants") and \
        identical(base / "workers_1" / "variants", base / "early_workers_2" / "variants")
    print(f"1-worker, 2-worker and 2-worker (as cosim run) results bit-identical: {same}")
    (base / "bench_sweep.json").write_text(json.dumps({"rows": list(rows.values()),
                                                       "identical": same, "n": n}, indent=2))
    print(f"run directories: {base}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
