"""Wall time of the humanoid stepping case: the C floor, the orchestrator's
compiled engine, and a hand-written fmpy loop, measured side by side.

Usage (from the repo root)::

    python bench/bench_stepping.py --fmu-dir DIR            # full run
    python bench/bench_stepping.py --fmu-dir DIR --quick    # fewer, shorter runs

The case is in ``bench/humanoid_case.py``. Timings are of the stepping loop
only (FMU instantiation and initialization excluded on every side), the
repetitions are interleaved (floor, engine, floor, engine, ...) because the
machine is shared, and min and median are printed. The floor's and the fmpy
loop's recordings are compared bit for bit with the engine's, so all three
provably do the same work.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import humanoid_case as hc  # noqa: E402

FMPY_C_CODE = Path(__import__("fmpy").__file__).parent / "c-code"


def build_floor(tmp: str) -> str:
    exe = str(Path(tmp) / "floor")
    subprocess.run(["gcc", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror",
                    f"-I{FMPY_C_CODE}", "-o", exe, str(Path(__file__).with_name("floor.c")),
                    "-ldl"], check=True)
    return exe


class Case:
    """One (n joints, seconds) case, ready to be timed repeatedly."""

    def __init__(self, joint, ctrl, n, seconds, tmp, exe):
        self.n, self.seconds = n, seconds
        self.table = hc.command_table(n, seconds)
        d = Path(tempfile.mkdtemp(prefix=f"case{n}_{seconds}_", dir=tmp))
        cmd = d / "cmd.bin"
        self.table.tofile(cmd)
        self.rec_file = d / "floor_rec.bin"
        cfg = d / "floor.cfg"
        cfg.write_text(hc.floor_config(joint, ctrl, n, seconds, str(cmd), str(self.rec_file)))
        self.floor_cmd = [exe, str(cfg)]
        self.slaves = hc.Slaves(joint, ctrl, n)
        self.slaves.snapshot()
        self.prog, self.engine = hc.engine_trial(self.slaves, self.table, seconds)

    def time_floor(self) -> float:
        out = subprocess.run(self.floor_cmd, check=True, capture_output=True, text=True).stdout
        return float(out.split()[1])

    def floor_recording(self) -> np.ndarray:
        return np.fromfile(self.rec_file).reshape(-1, 2 * self.n)

    def time_engine(self) -> float:
        self.slaves.restore()
        self.engine.reset_counters()
        t0 = time.perf_counter()
        self.engine.run(0, self.prog.n_ticks)
        return time.perf_counter() - t0

    def engine_recording(self) -> np.ndarray:
        return self.prog.recorders[0].buffer[:self.engine.rows_recorded(0)]

    def close(self):
        self.slaves.close()


def stats(xs):
    return min(xs), statistics.median(xs)


def interleaved(case: Case, reps: int):
    floor, eng = [], []
    for _ in range(reps):
        floor.append(case.time_floor())
        eng.append(case.time_engine())
    return floor, eng


def check_same(a: np.ndarray, b: np.ndarray, what: str) -> str:
    if a.shape != b.shape:
        return f"{what}: SHAPES DIFFER {a.shape} vs {b.shape}"
    if np.array_equal(a, b):
        return f"{what}: bit-identical ({a.shape[0]} samples x {a.shape[1]} signals)"
    return f"{what}: DIFFER, max |diff| = {np.max(np.abs(a - b)):.3g}"


def python_callback_cost(steps: int = 30000) -> tuple[float, float]:
    """Cost of one engine -> Python unit callback vs a direct Python call, s."""
    from fractions import Fraction

    from orchestrator.engine import Engine
    from orchestrator.protocol import Program, UnitOps

    class Noop:
        def exchange(self, t):
            pass

        def do_step(self, t, h):
            pass

    units = [UnitOps(f"p{i}", 1, 1e-3, python=Noop()) for i in range(10)]
    prog = Program(Fraction(1000), steps, np.zeros(1), units)
    eng = Engine(prog)
    t0 = time.perf_counter()
    eng.run(0, steps)
    t_cb = (time.perf_counter() - t0) / (2 * steps * len(units))
    t0 = time.perf_counter()
    for k in range(steps):
        for u in units:
            u.python.exchange(k * 1e-3)
        for u in units:
            u.python.do_step(k * 1e-3, 1e-3)
    t_py = (time.perf_counter() - t0) / (2 * steps * len(units))
    return t_cb, t_py


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", help="directory holding HydraulicJoint/ValveController .fmu")
    ap.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="FMI version (2)")
    ap.add_argument("--joints", type=int, default=37)
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated time, s (30)")
    ap.add_argument("--reps", type=int, default=5, help="interleaved repetitions (5)")
    ap.add_argument("--fmpy-seconds", type=float, default=1.0,
                    help="simulated time of the fmpy loop, scaled to --seconds (1)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the scaling runs")
    ap.add_argument("--quick", action="store_true", help="3 reps, 10 s, short scaling runs")
    args = ap.parse_args(argv)
    if args.quick:
        args.reps, args.seconds = 3, 10.0

    print(f"# bench_stepping  {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC  {hc.machine()}")
    with tempfile.TemporaryDirectory(prefix="bench_stepping_") as tmp:
        joint, ctrl = hc.find_fmus(args.fmu_dir, args.fmi, tmp)
        print(f"# FMI {args.fmi}: {joint.path}  {ctrl.path}")
        exe = build_floor(tmp)

        # -- the reference case ---------------------------------------------------
        n, T = args.joints, args.seconds
        print(f"\n## reference case: {n} {hc.JOINT} + {n} {hc.CTRL} at 1 kHz, "
              f"{n} commands at 120 Hz, {T:g} s; positions + commands recorded at 1 kHz")
        case = Case(joint, ctrl, n, T, tmp, exe)
        floor, eng = interleaved(case, args.reps)
        print(check_same(case.floor_recording(), case.engine_recording(), "floor vs engine"))
        fmpy_T = min(args.fmpy_seconds, T)
        case.slaves.restore()
        t0 = time.perf_counter()
        rec = hc.fmpy_loop(case.slaves, case.table, fmpy_T)
        t_fmpy = (time.perf_counter() - t0) * T / fmpy_T
        print(check_same(rec, case.engine_recording()[:rec.shape[0]],
                         f"fmpy loop ({fmpy_T:g} s) vs engine"))
        case.close()
        fmin, fmed = stats(floor)
        emin, emed = stats(eng)
        paired = [e / f for e, f in zip(eng, floor)]
        print(f"{'':24s}{'min s':>10s}{'median s':>10s}")
        print(f"{'floor (C)':24s}{fmin:10.3f}{fmed:10.3f}")
        print(f"{'engine (orchestrator)':24s}{emin:10.3f}{emed:10.3f}")
        print(f"{'fmpy loop (scaled)':24s}{t_fmpy:10.3f}{'':>10s}   "
              f"(ran {fmpy_T:g} s of simulated time, x{T / fmpy_T:g})")
        print(f"ratio engine/floor: min/min {emin / fmin:.3f}, median/median {emed / fmed:.3f}, "
              f"paired per rep min {min(paired):.3f} median {statistics.median(paired):.3f}"
              f"  (target <= 1.3)")
        print(f"ratio fmpy/floor:   {t_fmpy / fmin:.1f} (vs floor min), "
              f"{t_fmpy / fmed:.1f} (vs floor median)")

        t_cb, t_py = python_callback_cost()
        print(f"\nPython-unit callback from the C loop: {t_cb * 1e6:.2f} us per call "
              f"(a direct Python method call: {t_py * 1e6:.2f} us)")

        if args.no_scaling:
            return
        # -- scaling ------------------------------------------------------------------
        reps = 3
        T_n = 2.0 if args.quick else 5.0
        print(f"\n## cost vs number of joints ({T_n:g} s each, {reps} interleaved reps, min)")
        rows = [("joints", n_j, T_n) for n_j in (1, 10, 37, 100)]
        lengths = (2.0, 5.0, 10.0) if args.quick else (5.0, 10.0, 30.0)
        rows += [("seconds", 37, T_l) for T_l in lengths]
        results = {}
        for kind, n_j, T_c in rows:
            if (n_j, T_c) in results:
                continue
            c = Case(joint, ctrl, n_j, T_c, tmp, exe)
            f, e = interleaved(c, reps)
            c.close()
            results[(n_j, T_c)] = (min(f), min(e))
        for kind in ("joints", "seconds"):
            if kind == "seconds":
                print("\n## cost vs trial length (37 joints, "
                      f"{reps} interleaved reps, min)")
            print(f"{'joints':>7s}{'sim s':>7s}{'floor s':>10s}{'engine s':>10s}"
                  f"{'ratio':>7s}{'floor us/(joint*s)':>20s}{'engine us/(joint*s)':>21s}")
            per = []
            for k2, n_j, T_c in rows:
                if k2 != kind:
                    continue
                f, e = results[(n_j, T_c)]
                per.append(e / (n_j * T_c))
                print(f"{n_j:7d}{T_c:7g}{f:10.3f}{e:10.3f}{e / f:7.3f}"
                      f"{f / (n_j * T_c) * 1e6:20.1f}{e / (n_j * T_c) * 1e6:21.1f}")
            spread = max(per) / min(per)
            print(f"linearity: engine cost per joint-second varies by x{spread:.3f} "
                  f"over the {kind} range")


if __name__ == "__main__":
    main()
