"""The humanoid's joints as a scenario's set describes them, and their command limits."""
from __future__ import annotations

SET = "joints"   # default name of the joint set in the humanoid scenarios


def robot_of(scenario, set_name: str = SET):
    """The joints of a scenario's set as a :class:`plants.humanoid.robot.Robot`, in member order."""
    from plants.humanoid.robot import Robot, load_robot
    if set_name not in scenario.sets:
        raise ValueError(f"scenario '{scenario.name}' has no set '{set_name}' "
                         f"(sets: {', '.join(scenario.sets) or 'none'})")
    spec = scenario.sets[set_name]
    if spec.table_file is None:
        raise ValueError(f"set '{set_name}' needs a table (the humanoid joint table)")
    full = load_robot(spec.table_file)
    return Robot(joints=tuple(full[m] for m in spec.members), source=full.source)


def command_limits(robot, *, range_margin: float, rate_factor: float):
    """Command limits of the humanoid: joint range and a rate limit per joint.

    Parameters
    ----------
    robot : plants.humanoid.robot.Robot
        The joints.
    range_margin : float
        Fraction of each joint's range kept free at both ends, 1 (the end
        stops sit at the range limits).
    rate_factor : float
        Command rate limit as a multiple of the joint's rated speed, 1.

    Returns
    -------
    controllers.ilc.CommandLimits
        Range in rad (m), rate in rad/s (m/s).
    """
    from controllers.ilc import CommandLimits
    lo, hi = robot.column("lower"), robot.column("upper")
    span = hi - lo
    return CommandLimits(lower=lo + range_margin * span, upper=hi - range_margin * span,
                         rate=rate_factor * robot.column("rate_max"))


def limits_from_settings(robot, settings: dict):
    """:func:`command_limits` from a stage's or block's ``range_margin`` (default 0.02)
    and ``rate_factor`` (default 2.0): one default for every user of the limits."""
    return command_limits(robot, range_margin=float(settings.get("range_margin", 0.02)),
                          rate_factor=float(settings.get("rate_factor", 2.0)))
