"""Iterative learning control: the P-type update of seed 000 and the Q/L
update of seed 001, error measures, the stop rule, and lifted-system analysis."""
from controllers.ilc.metric import error_metric, joint_rms, relative_norm_percent
from controllers.ilc.ptype import CommandLimits, LimitedCommand, PTypeUpdate, enforce_limits, lead_shift, ptype_update
from controllers.ilc.stop_rule import StopRule
from controllers.ilc.zero_phase import butterworth_sos, zero_phase_lowpass

__all__ = [
    "CommandLimits", "LimitedCommand", "PTypeUpdate", "StopRule", "butterworth_sos", "enforce_limits",
    "error_metric", "joint_rms", "lead_shift", "ptype_update", "relative_norm_percent", "zero_phase_lowpass",
]
