"""The 37-joint hydraulic humanoid of seed 000: joint table and choreography."""
from .choreography import Choreography, choreograph, minimum_jerk
from .robot import JOINTS_CSV, Joint, JointTableError, Robot, load_robot, worn

__all__ = ["Choreography", "choreograph", "minimum_jerk", "JOINTS_CSV", "Joint",
           "JointTableError", "Robot", "load_robot", "worn"]
