"""What the Gantry-Tau study takes from seed 001 and compares with: the ILC
choices of sections 7-8 (defaults of the block settings), Table 1, the
sigma-bar values of eq. (33)-(34), and the four cases of section 7."""
from __future__ import annotations

PAPER = {
    "gamma": 0.9, "delta": 5, "tukey_r": 100, "tukey_alpha": 0.95,
    "case1_cutoff_hz": 10.0, "q_order": 2, "learn_up_to_hz": 30.0,
    "complementary_hz": (4.5, 2.625),
    "table1": {"1": (13.3, 36.1), "2a": (12.6, 23.9), "2b": (13.3, 25.2), "3": (10.3, 24.9)},
    "sigma": {"1": "0.90-0.93", "2a": "0.86", "2b": "0.93", "3": "0.95"},
}
"""ILC gain (1), shift (samples), Tukey ramp (samples) and taper, Q cutoffs (Hz),
complementary cutoffs x/y (Hz), Table 1 x/y (%), sigma-bar per case."""

CASES = ("1", "2a", "2b", "3")
CASE_TITLE = {"1": "Case 1 (motor angles)", "2a": "Case 2A (complementary filter)",
              "2b": "Case 2B (Kalman filter)", "3": "Case 3 (measured tool position)"}
