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


def python_callback_cost(steps: int = 30000) -> tuple[float, float, float]:
    """Cost of one engine -> Python unit callback, of a direct Python call,
    and of the alternative design (return from C at every tick, call the
    Python units from Python): one ``Engine.run`` per tick, s."""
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
    empty = Engine(Program(Fraction(1000), steps, np.zeros(1), []))
    t0 = time.perf_counter()
    for k in range(steps):
        empty.run(k, k + 1)
    t_ret = (time.perf_counter() - t0) / steps
    return t_cb, t_py, t_ret


def side_by_side(joint, ctrl, n, T, reps, fmpy_T, tmp, exe, title):
    """Floor, engine (interleaved) and the fmpy loop on one case; prints them."""
    print(f"\n## {title}")
    case = Case(joint, ctrl, n, T, tmp, exe)
    floor, eng = interleaved(case, reps)
    print(check_same(case.floor_recording(), case.engine_recording(), "floor vs engine"))
    fmpy_T = min(fmpy_T, T)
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
    n_calls = 2 * n * 3 * int(round(T * 1000))      # set, get, doStep per unit per step
    print(f"{'':24s}{'min s':>10s}{'median s':>10s}   ({reps} interleaved reps)")
    print(f"{'floor (C)':24s}{fmin:10.3f}{fmed:10.3f}")
    print(f"{'engine (orchestrator)':24s}{emin:10.3f}{emed:10.3f}")
    print(f"{'fmpy loop (scaled)':24s}{t_fmpy:10.3f}{'':>10s}   "
          f"(ran {fmpy_T:g} s of simulated time, x{T / fmpy_T:g})")
    print(f"ratio engine/floor: min/min {emin / fmin:.3f}, median/median {emed / fmed:.3f}, "
          f"paired per rep: min {min(paired):.3f}, median {statistics.median(paired):.3f}"
          f"  (target <= 1.3)")
    print(f"ratio fmpy/floor:   {t_fmpy / fmin:.1f} (vs floor min), "
          f"{t_fmpy / fmed:.1f} (vs floor median)")
    print(f"engine overhead over the floor: {(emin - fmin) / n_calls * 1e9:.1f} ns per FMI "
          f"call (min - min; {n_calls:,} calls); floor: {fmin / n_calls * 1e9:.1f} ns per call")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", help="directory holding HydraulicJoint/ValveController .fmu "
                    "(default: the built-in FMUs, built on demand)")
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
        n, T = args.joints, args.seconds
        side_by_side(joint, ctrl, n, T, args.reps, args.fmpy_seconds, tmp, exe,
                     f"reference case: {n} {hc.JOINT} + {n} {hc.CTRL} at 1 kHz, {n} commands "
                     f"at 120 Hz, {T:g} s; positions + commands recorded at 1 kHz")
        lj, lc = hc.find_fmus(args.fmu_dir, args.fmi, tmp, hc.LIGHT)
        side_by_side(lj, lc, n, T, args.reps, 5 * args.fmpy_seconds, tmp, exe,
                     f"overhead stress case: the same schedule with {2 * n} cheap "
                     f"{hc.CTRL} instances (see humanoid_case.LIGHT), {T:g} s")

        t_cb, t_py, t_ret = python_callback_cost()
        print(f"\nPython-unit callback from the C loop: {t_cb * 1e6:.2f} us per call "
              f"(a direct Python method call: {t_py * 1e6:.2f} us); the alternative, "
              f"returning to Python at every tick: {t_ret * 1e6:.2f} us per tick for the "
              f"Engine.run call alone")

        if args.no_scaling:
            return
        # -- scaling (the reference case) ---------------------------------------------
        reps = 3
        T_n = 2.0 if args.quick else 5.0
        rows = [("joints", n_j, T_n) for n_j in (1, 10, 37, 100)]
        lengths = (2.0, 5.0, 10.0) if args.quick else (5.0, 10.0, 30.0)
        rows += [("seconds", 37, T_l) for T_l in lengths]
        results = {}
        for _, n_j, T_c in rows:
            if (n_j, T_c) not in results:
                c = Case(joint, ctrl, n_j, T_c, tmp, exe)
                f, e = interleaved(c, reps)
                c.close()
                results[(n_j, T_c)] = (min(f), min(e))
        for kind, title in (("joints", f"cost vs number of joints ({T_n:g} s each)"),
                            ("seconds", "cost vs trial length (37 joints)")):
            print(f"\n## {title}, {reps} interleaved reps, min")
            print(f"{'joints':>7s}{'sim s':>7s}{'floor s':>10s}{'engine s':>10s}"
                  f"{'ratio':>7s}{'floor ms/(joint*s)':>20s}{'engine ms/(joint*s)':>21s}")
            per = []
            for k2, n_j, T_c in rows:
                if k2 != kind:
                    continue
                f, e = results[(n_j, T_c)]
                per.append(e / (n_j * T_c))
                print(f"{n_j:7d}{T_c:7g}{f:10.3f}{e:10.3f}{e / f:7.3f}"
                      f"{f / (n_j * T_c) * 1e3:20.2f}{e / (n_j * T_c) * 1e3:21.2f}")
            print(f"linearity: engine cost per joint-second (ms) varies by "
                  f"x{max(per) / min(per):.3f} (max/min) over the {kind} range")


if __name__ == "__main__":
    main()
