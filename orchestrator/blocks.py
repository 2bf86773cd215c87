"""Built-in between-trial blocks (registered in :mod:`orchestrator.registry`).

``p_type_ilc``: the P-type update of seed 000 section IV-A on a command
source, through :func:`controllers.ilc.ptype_update`, metric eq. (3)
(:func:`controllers.ilc.error_metric`). Study modules register their own.
"""
from __future__ import annotations

import numpy as np

from .registry import BlockOutput, register_block
from .scenario import parse_endpoint


def _source_port(ctx, text: str, what: str):
    ep = parse_endpoint(text)
    if ep is None or ep.unit not in ctx.scenario.sources:
        raise ValueError(f"{what}: '{text}' is not 'source.port' (sources: "
                         f"{', '.join(ctx.scenario.sources) or 'none'})")
    cols = [i for i, (p, _) in enumerate(ctx.system.source_columns(ep.unit)) if p == ep.port]
    if not cols:
        raise ValueError(f"{what}: source '{ep.unit}' has no port '{ep.port}'")
    return ep.unit, cols


@register_block("p_type_ilc")
class PTypeIlc:
    """θc(i+1) = θc(i) + γ·F[θd - θ](i), all members at once (seed 000 IV-A).

    Settings
    --------
    command : str
        ``source.port`` of the command this block rewrites (rad).
    reference : str
        ``source.port`` of the desired motion (rad), same rate as the command.
    measured : str
        Recorded signal of the measured motion (rad), recorded at the
        command's rate.
    gamma : float
        Learning gain, 1 (0.5 in the paper).
    cutoff_hz : float or None
        Zero-phase Butterworth cutoff of the error filter, Hz.
    order : int
        Order of one filter pass.
    lead : int
        Causal lead of the error, samples.
    lower, upper : float or str
        Command range, rad: a number or a column of the set's table.
    rate_limit : float or str
        Command rate limit, rad/s: a number or a column.
    """

    settings_keys = {k: "" for k in ("command", "reference", "measured", "gamma", "cutoff_hz",
                                     "order", "lead", "lower", "upper", "rate_limit")}
    required_settings = ("command", "reference", "measured", "gamma")

    def __init__(self, settings: dict, context):
        s = dict(settings)
        for k in ("command", "reference", "measured", "gamma"):
            if k not in s:
                raise ValueError(f"p_type_ilc: missing setting '{k}'")
        self.ctx = context
        self.src, self.cols = _source_port(context, s["command"], "p_type_ilc.command")
        self.ref_src, self.ref_cols = _source_port(context, s["reference"], "p_type_ilc.reference")
        self.measured = s["measured"]
        self.gamma = float(s["gamma"])
        self.cutoff = s.get("cutoff_hz")
        self.order = int(s.get("order", 2))
        self.lead = int(s.get("lead", 0))
        self.fs = context.source_rate(self.src)
        if context.source_rate(self.ref_src) != self.fs:
            raise ValueError("p_type_ilc: reference and command sources must have the same rate")
        self.limits = self._limits(s)

    def _limits(self, s):
        if not any(k in s for k in ("lower", "upper", "rate_limit")):
            return None
        from controllers.ilc import CommandLimits
        n = len(self.cols)
        src = self.ctx.scenario.sources[self.src]
        table = self.ctx.scenario.sets[src.for_each].table if src.for_each else None

        def vec(key, default):
            v = s.get(key, default)
            if isinstance(v, str):
                if table is None or v not in table:
                    raise ValueError(f"p_type_ilc.{key}: no column '{v}' in the set table")
                return np.array([float(x) for x in table[v]])
            return np.full(n, float(v))
        return CommandLimits(vec("lower", -np.inf), vec("upper", np.inf), vec("rate_limit", np.inf))

    def update(self, result, state) -> BlockOutput:
        from controllers.ilc import error_metric, ptype_update
        cmd = result.tables[self.src][:, self.cols]
        ref = result.tables[self.ref_src][:, self.ref_cols]
        if self.measured not in result.signals:
            raise ValueError(f"p_type_ilc.measured: '{self.measured}' is not recorded "
                             f"(recorded: {', '.join(result.signals)})")
        meas = result.signals[self.measured]
        meas = meas[:, None] if meas.ndim == 1 else meas
        if meas.shape != cmd.shape:
            raise ValueError(f"p_type_ilc: measured '{self.measured}' has shape {meas.shape}, "
                             f"the command {cmd.shape}: record it at the command's rate")
        err = ref - meas
        metric = error_metric(err)
        up = ptype_update(cmd, err, gamma=self.gamma, fs=self.fs, cutoff_hz=self.cutoff,
                          order=self.order, lead=self.lead, limits=self.limits)
        table = result.tables[self.src].copy()
        table[:, self.cols] = up.command
        return BlockOutput(tables={self.src: table}, metric=metric,
                           info={"clipped": int(up.n_clipped)})
