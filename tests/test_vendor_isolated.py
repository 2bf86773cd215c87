"""Out-of-process units: a crash or hang fails the trial with the unit's
name, the time and the FMU's last log lines; the master process survives and
the next trial runs. Also: two instances of a once-per-process FMU."""
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from orchestrator.protocol import UnitError
from orchestrator.units import FmuUnit
from orchestrator.vendor.isolated import IsolatedFmuUnit

sys.path.insert(0, str(Path(__file__).parent))
from vendor_fmus import faulty_fmus, run_loop, vendor_fmus  # noqa: E402,F401


def integrate(unit, n=100, u=2.0):
    """y' = k u from 0 at 1 kHz: y(t_n) = k u n h."""
    return run_loop({"x": (unit, Fraction(1000))}, [], {("x", "u"): lambda t: u}, n, Fraction(1000),
                    [("x", "y")])[:, 0]


def test_isolated_unit_gives_the_in_process_numbers(faulty_fmus):
    iso = IsolatedFmuUnit(faulty_fmus["Healthy"], 1000, parameters={"k": 3.0}, timeout_s=10)
    inproc = FmuUnit.load(faulty_fmus["Healthy"], 1000, parameters={"k": 3.0})
    a, b = integrate(iso), integrate(inproc)
    iso.close()
    assert np.array_equal(a, b)
    assert a[-1] == pytest.approx(3.0 * 2.0 * 99e-3, rel=1e-12)


@pytest.mark.parametrize("variant, status, call, line", [
    ("Crashing", "crashed", "SIGSEGV", "table lookup out of range"),
    ("Hanging", "timeout", "no answer within 1 s", "waiting for the solver license"),
], ids=["segfault", "hang"])
def test_crash_or_hang_fails_the_trial_and_the_master_survives(faulty_fmus, tmp_path, variant, status, call, line):
    unit = IsolatedFmuUnit(faulty_fmus[variant], 1000, parameters={"fault_time": 0.05}, timeout_s=1.0,
                           name="vendor_valve", log_dir=tmp_path)
    with pytest.raises(UnitError) as exc:
        integrate(unit)
    err = exc.value
    assert (err.unit, err.status) == ("vendor_valve", status)
    assert err.time == pytest.approx(0.05)                  # the step that failed, not the next exchange
    assert call in err.call
    assert any(line in ln for ln in err.log)               # last log lines survive the crash
    assert f"unit 'vendor_valve' failed at t=0.05 s" in str(err)
    assert (tmp_path / "vendor_valve.worker.log").read_text().count(line) == 1
    # the next trial: reset restarts the worker and runs again up to the fault
    unit.reset()
    s = np.zeros(2)
    unit.bind(s, {"u": 0}, {"y": 1})
    s[0] = 1.0
    for k in range(10):
        unit.exchange(k / 1000)
        unit.do_step(k / 1000, 1e-3)
    unit.exchange(0.01)
    assert s[1] == pytest.approx(0.01, rel=1e-12)
    unit.close()


def test_two_instances_of_a_once_per_process_fmu(faulty_fmus):
    first = FmuUnit.load(faulty_fmus["OncePerProcess"], 1000)
    with pytest.raises(UnitError, match="only one instance per process"):
        FmuUnit.load(faulty_fmus["OncePerProcess"], 1000, name="second")
    first.close()
    a = IsolatedFmuUnit(faulty_fmus["OncePerProcess"], 1000, parameters={"k": 1.0}, name="a")
    b = IsolatedFmuUnit(faulty_fmus["OncePerProcess"], 1000, parameters={"k": -2.0}, name="b")
    rec = run_loop({"a": (a, Fraction(1000)), "b": (b, Fraction(1000))}, [],
                   {("a", "u"): lambda t: 1.0, ("b", "u"): lambda t: 1.0}, 50, Fraction(1000),
                   [("a", "y"), ("b", "y")])
    a.close()
    b.close()
    assert rec[-1] == pytest.approx([49e-3, -98e-3], rel=1e-12)


def test_isolated_vendor_model_exchange(vendor_fmus):
    """The OpenModelica FMU's model-exchange interface, out of process."""
    pm = {"f": "f", "y": {"variable": "y", "unit": "m"}}
    iso = IsolatedFmuUnit(vendor_fmus["Mass_Damper"], 1000, port_map=pm, kind="ME")
    from orchestrator.vendor.model_exchange import ModelExchangeUnit
    me = ModelExchangeUnit(vendor_fmus["Mass_Damper"], 1000, port_map=pm)
    args = ([], {("p", "f"): lambda t: 100.0}, 50, Fraction(1000), [("p", "y")])
    a = run_loop({"p": (iso, Fraction(1000))}, *args)
    b = run_loop({"p": (me, Fraction(1000))}, *args)
    iso.close()
    assert np.array_equal(a, b) and np.ptp(a) > 0.1
