"""System identification: the joint model of seed 000 eq. (2), its inversion,
ARX/OE black-box models of seed 001 section 4, and excitation signals."""
from controllers.identification.blackbox import PolynomialModel, arx, oe, select_delay
from controllers.identification.excitation import chirp, prbs, step, white_noise
from controllers.identification.inversion import Choreography, choreographed_reference, invert_sopdt
from controllers.identification.sopdt import SopdtFit, StepDelay, fit_sopdt, simulate_sopdt, step_delay

__all__ = [
    "Choreography", "PolynomialModel", "SopdtFit", "StepDelay", "arx", "chirp", "choreographed_reference",
    "fit_sopdt", "invert_sopdt", "oe", "prbs", "select_delay", "simulate_sopdt", "step", "step_delay",
    "white_noise",
]
