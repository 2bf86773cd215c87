"""Cost and accuracy of the HydraulicJoint integrators (RK4 vs Rodas3).

Builds ``harness.c`` (which includes ``../model.c``, no FMI in the way) with
the FMU's compiler flags, drives the three presets and the 37 rows of
``plants/humanoid/joints.csv`` open loop for 2 s (valve-command pulses of
+-0.05 and a 1-11 Hz chirp of amplitude 0.1, the signal of
``tests/test_hydraulic_joint.py::test_substep_convergence``) and prints, per
joint: substeps per 1 ms step and CPU time per 1 ms step for RK4 at the
``h_int`` of joints.csv and for Rodas3 at :func:`stable_substep`, and the
maximum theta error of both against RK4 at 1e-6 s.

Usage (repo root)::

    python -m plants.hydraulic_joint.bench.substep_bench [--reps 3]
"""
from __future__ import annotations

import argparse
import ctypes
import csv
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from fmus.build import CFLAGS, INCLUDE_DIR
from plants.hydraulic_joint.presets import PRESETS
from plants.hydraulic_joint.substep import stable_substep

HERE = Path(__file__).resolve().parent
JOINTS_CSV = HERE.parents[1] / "humanoid" / "joints.csv"
DT = 1e-3  # communication step, s
#: joints.csv columns that are not HydraulicJoint parameters
NOT_PLANT = {"name", "group", "degradable", "K_theta", "K_dtheta", "K_F", "f_vel", "v_max"}


def build(out_dir: str) -> ctypes.CDLL:
    lib = Path(out_dir) / "hj_harness.so"
    flags = [f for f in CFLAGS if f not in ("-std=c99", "-fvisibility=hidden", "-Wpedantic")]
    subprocess.run(["gcc", "-shared", "-std=c11", *flags, f"-I{INCLUDE_DIR}", "-o", str(lib),
                    str(HERE / "harness.c"), "-lm"], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.hj_run.restype = ctypes.c_int
    dll.hj_take_substeps.restype = ctypes.c_long
    return dll


def test_signal(n: int = 2000) -> np.ndarray:
    """Valve command of the convergence test: +-0.05 pulses then a chirp, 1."""
    t = np.arange(n) * DT
    u = np.where((t >= 0.1) & (t < 0.5), 0.05, 0.0) - np.where((t >= 0.5) & (t < 0.9), 0.05, 0.0)
    tc = t - 1.0
    return np.where(t >= 1.0, 0.1 * np.sin(2 * np.pi * (tc + 5.0 * tc ** 2)), u)


def run(dll, params: dict, u: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(theta_true, p_a, p_b) rows per step, CPU seconds of the stepping and
    the mean number of Rodas3 substeps tried per step (0 for RK4)."""
    names = (ctypes.c_char_p * len(params))(*[k.encode() for k in params])
    vals = (ctypes.c_double * len(params))(*params.values())
    uu = np.ascontiguousarray(u, dtype=float)
    out = np.empty((len(u), 3))
    cpu = ctypes.c_double()
    dll.hj_take_substeps()
    rc = dll.hj_run(names, vals, len(params), uu.ctypes.data_as(ctypes.c_void_p), len(u),
                    ctypes.c_double(DT), out.ctypes.data_as(ctypes.c_void_p), ctypes.byref(cpu))
    if rc:
        raise RuntimeError(f"hj_run failed ({rc}) for {params}")
    return out, cpu.value, dll.hj_take_substeps() / len(u)


def joint_rows() -> dict[str, dict]:
    lines = [ln for ln in JOINTS_CSV.read_text().splitlines() if not ln.startswith("#")]
    return {r["name"]: {k: float(v) for k, v in r.items() if k not in NOT_PLANT}
            for r in csv.DictReader(lines)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timing repetitions (min is kept)")
    ap.add_argument("--only", default="", help="comma-separated joint names")
    args = ap.parse_args(argv)
    cases = {f"preset:{k}": dict(p.plant) for k, p in PRESETS.items()}
    cases.update(joint_rows())
    if args.only:
        cases = {k: v for k, v in cases.items() if k in args.only.split(",")}
    u = test_signal()
    with tempfile.TemporaryDirectory() as tmp:
        dll = build(tmp)
        print(f"{'joint':22s} {'n_rk4':>5s} {'us_rk4':>7s} {'err_rk4':>8s} {'n_ros':>5s} "
              f"{'us_ros':>7s} {'err_ros':>8s} {'speedup':>7s}")
        tot = np.zeros(2)
        for name, p in cases.items():
            ref, _, _ = run(dll, {**p, "integrator": 0.0, "h_int": 1e-6}, u)
            h_new = stable_substep(p)
            res = []
            for integ, h in ((0.0, p["h_int"]), (1.0, h_new)):
                times = []
                for _ in range(args.reps):
                    y, cpu, used = run(dll, {**p, "integrator": integ, "h_int": h}, u)
                    times.append(cpu)
                err = np.abs(y[:, 0] - ref[:, 0]).max()
                res.append((used or DT / h, min(times) / len(u) * 1e6, err))
            if not name.startswith("preset:"):  # the total is the humanoid's 37 joints
                tot += [res[0][1], res[1][1]]
            print(f"{name:22s} {res[0][0]:5.0f} {res[0][1]:7.2f} {res[0][2]:8.1e} {res[1][0]:5.2f} "
                  f"{res[1][1]:7.2f} {res[1][2]:8.1e} {res[0][1] / res[1][1]:7.1f}")
        print(f"{'37 joints':22s} {'':5s} {tot[0]:7.1f} {'':8s} {'':5s} {tot[1]:7.1f} {'':8s} "
              f"{tot[0] / tot[1]:7.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
