"""Planar Gantry-Tau mechanism (pymunk), kinematics, sensors and test path (seed 001)."""
from .kinematics import Kinematics
from .params import GantryParams
from .trajectory import SquarePath, square_path
from .unit import OUTPUTS, GantryTauUnit

__all__ = ["Kinematics", "GantryParams", "SquarePath", "square_path", "GantryTauUnit", "OUTPUTS"]
