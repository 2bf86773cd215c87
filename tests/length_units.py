"""Python units with declared port units, for the wiring's unit checks (tests only).

``Length(unit=...)`` outputs a constant length in the given unit; ``Gauge(unit=...)``
reads one. Settings pick the unit, so one scenario can wire mm to m.
"""
from __future__ import annotations

from orchestrator.units.mock import _Base
from orchestrator.units.protocol import PortInfo


class Length(_Base):
    """y = value, in ``unit`` (a constant source with a declared unit)."""

    parameters = {"value": PortInfo("value", start=1.0)}
    defaults = {"value": 1.0}
    feedthrough = {"y": set()}

    def __init__(self, unit="m", **settings):
        super().__init__(**settings)
        self.outputs = {"y": PortInfo("y", unit)}

    def exchange(self, t):
        self.sig[self.outs["y"]] = self.p["value"]


class Gauge(_Base):
    """An input ``u`` in ``unit``; records nothing itself (the recorder reads it)."""

    outputs = {"y": PortInfo("y")}
    feedthrough = {"y": {"u"}}

    def __init__(self, unit="m", **settings):
        super().__init__(**settings)
        self.inputs = {"u": PortInfo("u", unit)}

    def exchange(self, t):
        self.sig[self.outs["y"]] = self.sig[self.ins["u"]]


class Summer(_Base):
    """Inputs ``q_0 .. q_{n-1}`` in ``unit`` (a fan-in destination), ``total`` their sum."""

    def __init__(self, unit="m", n=3, **settings):
        super().__init__(**settings)
        self.inputs = {f"q_{i}": PortInfo(f"q_{i}", unit) for i in range(int(n))}
        self.outputs = {"total": PortInfo("total", unit)}
        self.feedthrough = {"total": set(self.inputs)}

    def exchange(self, t):
        self.sig[self.outs["total"]] = sum(self.sig[self.ins[p]] for p in self.inputs)
