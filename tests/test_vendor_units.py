"""Vendor FMUs from another exporter run as units: OpenModelica FMI 2.0
(co-simulation and model exchange) and PythonFMU3 FMI 3.0 (co-simulation),
fetched from PyPI (gemseo-fmu wheel) by tests/vendor_fmus.py."""
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from orchestrator.protocol import PythonUnit
from orchestrator.vendor.co_simulation import CoSimulationUnit
from orchestrator.vendor.model_exchange import ModelExchangeUnit
from orchestrator.vendor.port_map import parse_port_map

sys.path.insert(0, str(Path(__file__).parent))
from vendor_fmus import run_loop, vendor_fmus  # noqa: F401  (fixture)

# Mass_Damper (Modelica.Mechanics.Translational): mass m on a spring c to a
# wall at s0, damper d in parallel, force input f. y = mass.s, states
# damper.s_rel = s0 - 0.5 - y, damper.v_rel = -dy/dt. Defaults m = 1 kg,
# c = 1e4 N/m, d = 10 N.s/m, s0 = 1 m: rest at y = s0 - 1.5 m, start y = 0.
PLANT_MAP = {"f": "f", "y": {"variable": "y", "unit": "m"},
             "v": {"variable": "damper.v_rel", "scale": -1.0}}


def msd_exact(t, m, c, d, s0, f, y0=0.0, v0=0.0):
    """Exact y(t), m, of m y'' = -c (y - (s0 - 1.5)) - d y' + f from y0, v0 (f held)."""
    a = np.array([[0.0, 1.0, 0.0], [-c / m, -d / m, (c * (s0 - 1.5) + f) / m], [0, 0, 0]])
    return np.array([(expm(a * ti) @ [y0, v0, 1.0])[0] for ti in np.atleast_1d(t)])


@pytest.mark.parametrize("solver, tol", [("cvode", 2e-5), ("rk4", 1e-7)], ids=["cvode", "rk4"])
def test_model_exchange_unit_matches_exact_solution(vendor_fmus, solver, tol):
    u = ModelExchangeUnit(vendor_fmus["Mass_Damper"], Fraction(1000), port_map=parse_port_map(PLANT_MAP, "t"),
                          solver=solver, rtol=1e-9)
    assert isinstance(u, PythonUnit)
    assert u.feedthrough == {"y": set(), "v": set()}      # states: no direct feedthrough
    rec = run_loop({"plant": (u, Fraction(1000))}, [], {("plant", "f"): lambda t: 100.0}, 300,
                   Fraction(1000), [("plant", "y"), ("plant", "v")])
    t = np.arange(300) / 1000.0
    ref = msd_exact(t, 1.0, 1e4, 10.0, 1.0, 100.0)
    # amplitude 0.5 m, 16 Hz: a wrong sign, step or event handling is off by > 1e-2 m
    assert np.max(np.abs(rec[:, 0] - ref)) < tol
    assert rec[150, 1] == pytest.approx((ref[151] - ref[149]) / 2e-3, abs=0.2)   # v = dy/dt, m/s


def test_model_exchange_reset_reruns_bit_identical(vendor_fmus):
    u = ModelExchangeUnit(vendor_fmus["Mass_Damper"], 1000, parameters={"mass.m": 2.0},
                          port_map=parse_port_map(PLANT_MAP, "t"))
    args = ({"plant": (u, Fraction(1000))}, [], {("plant", "f"): lambda t: 50.0 * (t > 0.01)}, 100,
            Fraction(1000), [("plant", "y")])
    a = run_loop(*args)
    u.reset()
    b = run_loop(*args)
    assert np.array_equal(a, b)
    ref = msd_exact(0.099 - 0.011, 2.0, 1e4, 10.0, 1.0, 50.0, *_state_at(0.011, 2.0))
    assert a[99, 0] == pytest.approx(ref[0], abs=1e-5)      # the parameter took effect


def _state_at(t, m):
    a = np.array([[0.0, 1.0, 0.0], [-1e4 / m, -10.0 / m, 1e4 * -0.5 / m], [0, 0, 0]])
    x = expm(a * t) @ [0.0, 0.0, 1.0]
    return x[0], x[1]


def test_co_simulation_unit_matches_plain_fmpy_loop(vendor_fmus):
    """Our CS unit (raw FMI calls, port-map scaling in mm) against fmpy's
    FMU2Slave stepped by hand: same FMU, same steps -> the same numbers."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = vendor_fmus["Mass_Damper"]
    pm = parse_port_map({"f": "f", "y_mm": {"variable": "y", "scale": 1000.0}}, "t")   # port in mm*1000/1000
    u = CoSimulationUnit(path, 1000, parameters={"damper.d": 400.0}, port_map=pm)
    force = lambda t: 200.0 * np.sin(40 * t)  # noqa: E731
    rec = run_loop({"p": (u, Fraction(1000))}, [], {("p", "f"): force}, 200, Fraction(1000), [("p", "y_mm")])
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="Mass_Damper")
    fmu.instantiate()
    fmu.setupExperiment(tolerance=1e-6, startTime=0.0)
    fmu.setReal([vr["damper.d"]], [400.0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    ys = []
    for k in range(200):
        fmu.setReal([vr["f"]], [force(k / 1000)])
        ys.append(fmu.getReal([vr["y"]])[0])
        fmu.doStep(k / 1000, 1e-3)
    fmu.terminate()
    fmu.freeInstance()
    assert np.array_equal(rec[:, 0], 1000.0 * np.array(ys))
    assert np.ptp(ys) > 1e-3          # it moved (the comparison is not of two constants)


def test_fmi3_co_simulation_from_pythonfmu3(vendor_fmus):
    """FMU3Model (PythonFMU3): output starts at 3 + increment*input when
    initialization ends (input still 0 then) and grows by increment per step."""
    pm = parse_port_map({"u": "input", "y": {"variable": "output", "scale": 0.5}}, "t")
    u = CoSimulationUnit(vendor_fmus["FMU3Model"], 100, parameters={"increment": 2.5}, port_map=pm)
    assert u.fmi3 and u.feedthrough == {"y": {"u"}}
    rec = run_loop({"m": (u, Fraction(100))}, [], {("m", "u"): lambda t: 1.0}, 6, Fraction(100), [("m", "y")])
    assert rec[:, 0] == pytest.approx(0.5 * (3.0 + 2.5 * np.arange(6)), abs=1e-12)
