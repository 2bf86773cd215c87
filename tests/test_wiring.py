"""Connection checks of the wiring: a port in one unit wired to a port in another.

Same dimension is not enough: mm wired to m with gain 1 is off by 1000 and must be
refused; a gain (the conversion) or ``unit_check: false`` makes it intended.
"""
import textwrap

import numpy as np
import pytest

from orchestrator.checks.validate import load_scenario
from orchestrator.running.system import System
from orchestrator.running.trial import run_trial
from orchestrator.scenario.types import ScenarioError


def scenario(tmp_path, src_unit, dst_unit, conn="src.y -> dst.u"):
    p = tmp_path / "u.yaml"
    p.write_text(textwrap.dedent(f"""
        name: units
        duration_s: 0.2
        units:
          src: {{python: "length_units:Length", rate: 10, settings: {{unit: "{src_unit}"}},
                 parameters: {{value: 2.5}}}}
          dst: {{python: "length_units:Gauge", rate: 10, settings: {{unit: "{dst_unit}"}}}}
        connections:
          - {conn}
        record:
          r: {{rate: 10, signals: [dst.y]}}
        """))
    return p


@pytest.mark.parametrize("src, dst", [("mm", "m"), ("m", "mm"), ("deg", "rad"), ("bar", "Pa"), ("m", "rad")],
                         ids=["mm-m", "m-mm", "deg-rad", "bar-Pa", "m-rad"])
def test_a_unit_mismatch_at_gain_1_is_refused_with_line_and_hint(tmp_path, src, dst):
    with pytest.raises(ScenarioError) as e:
        load_scenario(scenario(tmp_path, src, dst))
    text = "\n".join(e.value.problems)
    assert f"u.yaml:9: connections[0]: unit mismatch: 'src.y' is in {src}, 'dst.u' in {dst}" in text, text
    assert "gain: " in text and "on this connection" in text     # the hint says how to convert


def test_the_converting_gain_is_accepted_and_applied(tmp_path):
    s = load_scenario(scenario(tmp_path, "mm", "m", "{from: src.y, to: dst.u, gain: 0.001}"))
    with System(s) as system:
        r = run_trial(system)
    np.testing.assert_allclose(r.signals["dst.y"], 2.5e-3, rtol=1e-15)   # 2.5 mm read as 2.5e-3 m


def test_same_unit_and_unit_check_false_connect_unchanged(tmp_path):
    for conn, src, dst in (("src.y -> dst.u", "mm", "mm"),
                           ("{from: src.y, to: dst.u, unit_check: false}", "mm", "m")):
        s = load_scenario(scenario(tmp_path, src, dst, conn))
        with System(s) as system:
            r = run_trial(system)
        np.testing.assert_array_equal(r.signals["dst.y"], 2.5)
