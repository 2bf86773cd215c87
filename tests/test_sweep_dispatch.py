"""Sweeps on a real Dask LocalCluster (orchestrator.sweeps.dispatch): results, faults, resume.

Two tests, kept short for CI on 2 cores: the demo joint with 2 trials per
variant. Results are compared bit for bit (np.array_equal on every trial
dataset, == on every summary error): the variants are deterministic
(seeded noise, exact tick times), so any difference is a bug in how a
variant's scenario is built or run on a worker.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from orchestrator.campaigns.campaign import run_study
from orchestrator.checks.validate import load_scenario
from orchestrator.sweeps.dispatch import run_sweep
from orchestrator.sweeps.expand import load_sweep

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenarios" / "demo_joint.yaml"
K = "units.valve.parameters.K_theta"
ARMED = "units.crash.parameters.armed"

#: demo_joint with 2 trials and a python unit that can end its own process
BASE = """
units:
  crash:                       # ends its worker process at 0.5 s when armed (units/mock.py: ExitAt)
    python: orchestrator.units.mock:ExitAt
    rate: 1000
    parameters: {armed: 0}
"""


def scenario(tmp_path: Path, name: str, sweep: str) -> Path:
    text = DEMO.read_text().replace("file: demo/command.csv",
                                    f"file: {DEMO.parent}/demo/command.csv")
    text = text.replace("max_trials: 8", "max_trials: 2")
    text = text.replace("\nunits:\n", "\nunits:\n" + BASE.split("units:\n", 1)[1], 1)
    p = tmp_path / name
    p.write_text(text + "\nsweep:\n" + sweep)
    return p


def trial_data(run_dir: Path) -> dict:
    """Every dataset of every trial file, and the summary's per-trial errors."""
    out = {}
    for f in sorted((run_dir / "trials").glob("trial_*.h5")):
        with h5py.File(f) as h:
            h.visititems(lambda name, obj: out.__setitem__(f"{f.name}/{name}", obj[()])
                         if isinstance(obj, h5py.Dataset) else None)
    summ = json.loads((run_dir / "summary.json").read_text())
    out["errors"] = [t["error"] for t in summ["trials"]]
    return out


def assert_identical(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


@pytest.fixture(scope="module")
def two_worker_sweep(tmp_path_factory):
    """4 variants on 2 workers: 2 good, a bad parameter (K_theta < 0), one that kills its worker."""
    tmp = tmp_path_factory.mktemp("sweep2")
    p = scenario(tmp, "sweep.yaml", f"  zip:\n    {K}: [1.5, 3.0, -1.0, 2.0]\n"
                                    f"    {ARMED}: [0, 0, 0, 1]\n")
    scen, sweep = load_sweep(p)
    out = tmp / "out"
    r = run_sweep(scen, sweep, out, workers=2, quiet=True)
    return p, sweep, out, r


def test_sweep_on_two_workers_faults_stay_with_their_variant(two_worker_sweep, tmp_path):
    p, sweep, out, r = two_worker_sweep
    doc = json.loads((out / "sweep.json").read_text())
    by_k = {v["values"][K]: v for v in doc["variants"]}
    assert (r.n_variants, r.n_done, r.n_failed) == (4, 2, 2)
    assert by_k[1.5]["status"] == by_k[3.0]["status"] == "done"
    # the bad parameter fails its variant with the FMU's own message
    bad = by_k[-1.0]
    assert bad["status"] == "failed"
    assert "K_theta = -1 is invalid (must be >= 0)" in bad["message"], bad["message"]
    # the process-killing variant: retried once, then failed with its worker's last log lines
    dead = by_k[2.0]
    assert dead["status"] == "failed"
    assert "worker running it died" in dead["message"] and "variant.log" in dead["message"]
    log = (out / "variants" / dead["id"] / "variant.log").read_text()
    assert log.count(f"variant {dead['id']} on ") == 2          # the first run and one retry
    # each good variant equals the same values run alone, in this process
    for k in (1.5, 3.0):
        v = by_k[k]
        alone = tmp_path / f"alone_{k}"
        scen = load_scenario(p, overrides={K: k, ARMED: 0})
        assert run_study(scen, alone)[0] == "ok"
        assert_identical(trial_data(out / "variants" / v["id"]), trial_data(alone))
        assert v["metrics"]["best_error"] == json.loads((alone / "summary.json").read_text())["best_error"]
    # sweep.csv: one row per variant, axes and metrics as columns
    rows = (out / "sweep.csv").read_text().splitlines()
    # with SI units: K_theta's from the ValveController FMU (1/rad), the errors in the
    # p_type_ilc metric's unit (joint.theta: rad), counts 1, times s; text bare
    assert rows[0] == (f"id,status,{K} (1/rad),{ARMED} (1),best_error (rad),first_error (rad),"
                       f"last_error (rad),n_trials (1),best_trial (1),stopped_because,"
                       f"wall_time_s (s),message")
    assert len(rows) == 5
    doc = json.loads((out / "sweep.json").read_text())
    assert [a["unit"] for a in doc["axes"]] == ["1/rad", "1"]
    summ = json.loads((out / "variants" / by_k[1.5]["id"] / "summary.json").read_text())
    assert doc["metric_units"]["best_error"] == summ["metric_unit"] == "rad"


def test_interrupted_then_resumed_on_one_worker_equals_uninterrupted(two_worker_sweep, tmp_path):
    """Ctrl-C after the first variant (exit 130, the finished variant's figures and a
    partial report written), then --resume on an existing cluster (--scheduler); the same values as the 2-worker sweep's good variants, so the same ids, and
    bit-identical results."""
    _, _, out2, _ = two_worker_sweep
    p = scenario(tmp_path, "sweep.yaml", f"  zip:\n    {K}: [1.5, 3.0]\n    {ARMED}: [0, 0]\n")
    out = tmp_path / "out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "orchestrator.cli", "run", str(p), "--out", str(out),
           "--workers", "1", "--quiet"]
    # the child gets the default SIGINT even when this process ignores it (a job started
    # in the background by a non-interactive shell inherits SIGINT ignored)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        done = 0                      # each variant's checkpoint: variants/<id>/variant.json
        for f in out.glob("variants/*/variant.json"):
            try:
                done += json.loads(f.read_text())["status"] == "done"
            except (OSError, ValueError, KeyError):
                pass
        if done >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    # it writes the finished variant's figures before it exits (matplotlib: seconds on
    # an idle core, minutes on a machine at load 11, where 120 s timed out)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 130, err
    assert f"cosim run --resume {out}" in err
    counts = json.loads((out / "sweep.json").read_text())["counts"]
    assert counts["done"] == 1, counts                  # the finished one is kept
    # the finished variant's figures and a report that says one is missing
    report = (out / "report.md").read_text()
    assert "**Partial:** 1 of 2 variants are missing" in report, report
    assert f"cosim run --resume {out}` runs the missing ones" in report
    assert (out / "plots" / f"best_error__vs__{K}.png").is_file()
    # resumed on an existing cluster (--scheduler), as on a real one
    from distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "--resume", str(out),
                            "--scheduler", cluster.scheduler_address, "--quiet"], env=env,
                           capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["counts"] == {"done": 2, "failed": 0, "pending": 0}
    assert "Partial" not in (out / "report.md").read_text()       # rewritten, complete
    for v in doc["variants"]:
        assert_identical(trial_data(out / "variants" / v["id"]),
                         trial_data(out2 / "variants" / v["id"]))


SIG = "units.crash.parameters.signal"


def test_cli_sweep_with_a_segfaulting_variant_exits_1_with_the_failed_count(two_worker_sweep,
                                                                           tmp_path):
    """`cosim run` of a sweep on 2 workers: a variant whose unit kills its worker with a
    real SIGSEGV (os.kill of its own pid, signal 11: the way an FMU's null dereference
    ends a process) is retried once, then failed alone; a bad parameter fails alone;
    the good variant finishes, bit-identical to the same values in the 2-worker sweep
    (the disarmed crash unit records nothing). Exit 1, the count printed."""
    _, _, out2, _ = two_worker_sweep
    p = scenario(tmp_path, "sweep.yaml", f"  zip:\n    {K}: [1.5, -1.0, 2.0]\n"
                                         f"    {ARMED}: [0, 0, 1]\n    {SIG}: [0, 0, 11]\n")
    out = tmp_path / "out"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(p), "--out",
                        str(out), "--workers", "2"], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 1, r.stderr
    assert f"2 of 3 variants failed (messages in {out / 'sweep.json'}); the 1 finished are kept" \
        in r.stderr
    by_k = {v["values"][K]: v for v in json.loads((out / "sweep.json").read_text())["variants"]}
    assert [by_k[k]["status"] for k in (1.5, -1.0, 2.0)] == ["done", "failed", "failed"]
    assert "K_theta = -1 is invalid" in by_k[-1.0]["message"]
    seg = by_k[2.0]
    assert "worker running it died" in seg["message"], seg["message"]
    log = (out / "variants" / seg["id"] / "variant.log").read_text()
    assert log.count(f"variant {seg['id']} on ") == 2            # the first run and one retry
    # the status lines (stderr, with the progress bar) name it too
    assert f"variant {seg['id']}" in r.stderr and "FAILED" in r.stderr
    ref = next(v for v in json.loads((out2 / "sweep.json").read_text())["variants"]
               if v["values"][K] == 1.5)
    assert_identical(trial_data(out / "variants" / by_k[1.5]["id"]),
                     trial_data(out2 / "variants" / ref["id"]))
