"""The humanoid's learning law and the ``humanoid_ilc`` block (seed 000, sec. IV-A)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orchestrator.registry import BlockOutput, register_block
from orchestrator.studies.humanoid.joints import SET, limits_from_settings, robot_of
from orchestrator.studies.humanoid.tables import columns, measured, source_port


@dataclass(frozen=True)
class IlcLaw:
    """``theta_c(i+1) = theta_c(i) + gamma F[e(i)](j + lead)`` with the command limits.

    Parameters
    ----------
    gamma : float
        Learning gain, 1 (0.5 in the paper).
    fs : float
        Command rate, Hz.
    cutoff_hz : float or None
        Cutoff of the zero-phase Butterworth error filter ``F``, Hz (None: no filter).
    order : int
        Order of one filter pass.
    lead : int
        Error time shift, samples (0 in the paper).
    limits : controllers.ilc.CommandLimits
        Joint range (rad, m) and rate (rad/s, m/s) limits.
    """

    gamma: float
    fs: float
    cutoff_hz: float | None
    order: int
    lead: int
    limits: object

    @classmethod
    def from_settings(cls, s: dict, robot, fs: float, *, gamma: float, cutoff_hz) -> "IlcLaw":
        """The law from ``order`` (2), ``lead`` (0), ``range_margin``, ``rate_factor``."""
        return cls(gamma=float(gamma), fs=float(fs),
                   cutoff_hz=None if cutoff_hz is None else float(cutoff_hz),
                   order=int(s.get("order", 2)), lead=int(s.get("lead", 0)),
                   limits=limits_from_settings(robot, s))

    def update(self, command: np.ndarray, error: np.ndarray):
        """One update (:func:`controllers.ilc.ptype_update`): next command and clip counts."""
        from controllers.ilc import ptype_update
        return ptype_update(command, error, gamma=self.gamma, fs=self.fs,
                            cutoff_hz=self.cutoff_hz, order=self.order, lead=self.lead,
                            limits=self.limits)


@register_block("humanoid_ilc")
class HumanoidIlc:
    """P-type ILC on all joints at once with the humanoid's command limits.

    ``theta_c(i+1)(j) = theta_c(i)(j) + gamma F[e(i)](j + lead)``, ``e = theta_d -
    theta`` (rad, m), ``F`` a zero-phase Butterworth low-pass
    (:class:`IlcLaw`, :func:`controllers.ilc.ptype_update`), then the joint
    range (minus ``range_margin``) and a rate limit of ``rate_factor`` times
    each joint's rated speed (:func:`.joints.command_limits`). The metric is
    eq. (3) (:func:`controllers.ilc.error_metric`); each trial's entry in
    summary.json also gets the per-joint RMS error (rad, m) and the clip counts.
    """

    settings_keys = {
        "command": "source.port of the command rewritten between trials",
        "reference": "source.port of the choreographed motion",
        "measured": "recorded joint position at the command rate",
        "gamma": "learning gain, 1 (0.5 in the paper)",
        "cutoff_hz": "zero-phase Butterworth cutoff of the error filter, Hz (null: none)",
        "order": "order of one filter pass",
        "lead": "error time shift, samples (0 in the paper)",
        "range_margin": "fraction of the range kept off the end stops",
        "rate_factor": "command rate limit, multiple of the joint's rated speed",
        "set": "joint set (default joints)",
    }

    def __init__(self, settings: dict, context):
        s = dict(settings or {})
        for k in ("gamma", "cutoff_hz"):
            if k not in s:
                raise ValueError(f"humanoid_ilc: missing setting '{k}'")
        scen = context.scenario
        self.src, self.port = source_port(scen, s.get("command", "command.theta_c"),
                                          "humanoid_ilc.command")
        self.ref_src, self.ref_port = source_port(scen, s.get("reference", "reference.theta_d"),
                                                  "humanoid_ilc.reference")
        self.measured = s.get("measured", "joint.theta")
        self.robot = robot_of(scen, s.get("set", SET))
        self.cols = columns(scen, self.src, self.port, self.robot.names)
        self.ref_cols = columns(scen, self.ref_src, self.ref_port, self.robot.names)
        self.fs = context.source_rate(self.src)
        if context.source_rate(self.ref_src) != self.fs:
            raise ValueError("humanoid_ilc: reference and command must have the same rate")
        self.law = IlcLaw.from_settings(s, self.robot, self.fs, gamma=s["gamma"],
                                        cutoff_hz=s["cutoff_hz"])

    def update(self, result, state) -> BlockOutput:
        from controllers.ilc import error_metric, joint_rms
        cmd = result.tables[self.src][:, self.cols]
        ref = result.tables[self.ref_src][:, self.ref_cols]
        meas = measured(result, self.measured)
        if meas.shape != cmd.shape:
            raise ValueError(f"humanoid_ilc: '{self.measured}' has shape {meas.shape}, the "
                             f"command {cmd.shape}: record it at the command rate")
        if not np.any(ref):
            raise ValueError("humanoid_ilc: the reference is all zeros: take it from the "
                             "nominal stage (tables_from)")
        err = ref - meas
        up = self.law.update(cmd, err)
        table = np.array(result.tables[self.src], float)
        table[:, self.cols] = up.command
        return BlockOutput(tables={self.src: table}, metric=error_metric(err),
                           info={"joint_rms": joint_rms(err).tolist(),
                                 "n_range_clipped": int(up.n_range_clipped.sum()),
                                 "n_rate_clipped": int(up.n_rate_clipped.sum())})
