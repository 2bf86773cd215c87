"""The 37-joint hydraulic humanoid of seed 000, section III-A, as typed records.

The joint table ``joints.csv`` (next to this module) holds one row per joint:
its name and group, its range and rest pose, whether the wear scenario
degrades it, and the parameters of the two FMUs that make the joint: the
``HydraulicJoint`` plant and its ``ValveController`` (eq. (1)). Column names
that are FMU parameters are exactly the FMU variable names; the few
descriptive columns are listed in :data:`META_COLUMNS`. Where the numbers
come from is in ``README.md`` (same folder).

Units are SI throughout: rad for rotary joints, m for the two linear
shoulder joints (``linear = 1``), and the matching N·m / N, kg·m² / kg.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np

from .choreography import Choreography, choreograph
from .sizing import rated_speed

#: The joint table shipped with the package.
JOINTS_CSV = Path(__file__).with_name("joints.csv")

#: Columns that describe the joint rather than parameterise an FMU.
META_COLUMNS = ("name", "group", "degradable")

#: HydraulicJoint parameters every row must give: range, rest pose and what
#: the rated speed is computed from.
REQUIRED_PLANT = ("linear", "theta_min", "theta_max", "theta0", "r", "A_a", "Q_rated")

#: Parameters of the ValveController FMU (eq. (1) of seed 000); every other
#: numeric column is a HydraulicJoint parameter.
VALVE_PARAMETERS = ("K_theta", "K_dtheta", "K_F", "f_vel", "v_max")

#: Joint groups of section III-A and how many joints each has.
GROUP_SIZES = MappingProxyType({"lower_body": 4, "upper_body": 3, "shoulder": 2,
                                "arm": 14, "finger": 10, "head": 3, "mouth": 1})


class JointTableError(ValueError):
    """The joint table is malformed; the message names file, line and column."""


@dataclass(frozen=True)
class Joint:
    """One joint of the humanoid.

    Attributes
    ----------
    name : str
        Joint name, e.g. ``l_elbow_bend``.
    group : str
        One of :data:`GROUP_SIZES`.
    lower, upper : float
        Range of motion, rad (m for a linear joint).
    rest : float
        Rest pose at the start and end of an animation, rad or m.
    rate_max : float
        Rated speed at full valve opening without load, rad/s (m/s).
    degradable : bool
        True if the wear scenario (seed 000, section V-A) cuts its K_theta.
    plant : Mapping[str, float]
        HydraulicJoint parameters by FMU variable name, SI.
    valve : Mapping[str, float]
        ValveController parameters by FMU variable name, SI.
    """

    name: str
    group: str
    lower: float
    upper: float
    rest: float
    rate_max: float
    degradable: bool
    plant: Mapping[str, float] = field(default_factory=dict)
    valve: Mapping[str, float] = field(default_factory=dict)

    @property
    def linear(self) -> bool:
        """True for a linear joint (positions in m)."""
        return bool(self.plant["linear"])

    @property
    def mid(self) -> float:
        """Middle of the range, rad or m (where identification excites it)."""
        return 0.5 * (self.lower + self.upper)

    @property
    def span(self) -> float:
        """Width of the range, rad or m."""
        return self.upper - self.lower


@dataclass(frozen=True)
class Robot:
    """The joints in table order, with lookups by name and group."""

    joints: tuple[Joint, ...]
    source: Path

    def __len__(self) -> int:
        return len(self.joints)

    def __iter__(self):
        return iter(self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        """Joint names in table order."""
        return tuple(j.name for j in self.joints)

    def __getitem__(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(f"no joint {name!r} in {self.source}; joints: {', '.join(self.names)}")

    def group(self, group: str) -> tuple[Joint, ...]:
        """Joints of one group, in table order."""
        if group not in GROUP_SIZES:
            raise KeyError(f"unknown group {group!r}; groups: {', '.join(GROUP_SIZES)}")
        return tuple(j for j in self.joints if j.group == group)

    def column(self, key: str) -> np.ndarray:
        """One numeric column over all joints (meta, plant or valve parameter)."""
        out = []
        for j in self.joints:
            if key in j.plant:
                out.append(j.plant[key])
            elif key in j.valve:
                out.append(j.valve[key])
            elif key in ("lower", "upper", "rest", "rate_max"):
                out.append(float(getattr(j, key)))
            else:
                raise KeyError(f"no column {key!r} in {self.source}")
        return np.asarray(out, float)

    def choreography(self, *, seed: int = 0, duration: float = 30.0, rate: float = 120.0,
                     **options) -> Choreography:
        """The seeded animation of :func:`choreograph` for these joints.

        Parameters
        ----------
        seed : int
            Seed of the animation.
        duration : float
            Length, s.
        rate : float
            Command rate, Hz.
        **options
            ``margin``, ``speed_fraction``, ``hold`` of :func:`choreograph`.
        """
        return choreograph(self.names, [j.group for j in self.joints],
                           self.column("lower"), self.column("upper"), self.column("rest"),
                           self.column("rate_max"), duration=duration, rate=rate, seed=seed,
                           **options)


def _parse_bool(text: str) -> bool | None:
    return {"true": True, "1": True, "false": False, "0": False}.get(text.strip().lower())


def load_robot(path: str | Path = JOINTS_CSV) -> Robot:
    """Read a joint table into a :class:`Robot`.

    Parameters
    ----------
    path : str or pathlib.Path
        CSV file with a header row; see :data:`META_COLUMNS` and
        :data:`VALVE_PARAMETERS`. Lines starting with ``#`` are comments.

    Returns
    -------
    Robot
        The joints in file order.

    Raises
    ------
    JointTableError
        Listing every problem as ``file:line: column: message``.

    Examples
    --------
    >>> robot = load_robot()
    >>> len(robot), robot["l_elbow_bend"].group
    (37, 'arm')
    """
    path = Path(path)
    problems: list[str] = []
    joints: list[Joint] = []
    with path.open(newline="") as fh:
        lines = [(i + 1, line) for i, line in enumerate(fh) if not line.lstrip().startswith("#")]
    reader = csv.reader([line for _, line in lines])
    rows = list(reader)
    if not rows:
        raise JointTableError(f"{path}: empty joint table")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in META_COLUMNS + REQUIRED_PLANT + VALVE_PARAMETERS if c not in header]
    if missing:
        raise JointTableError(f"{path}:{lines[0][0]}: header lacks column(s) "
                              f"{', '.join(missing)}; it has {', '.join(header)}")
    seen: set[str] = set()
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        where = f"{path}:{lineno}"
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            problems.append(f"{where}: {len(row)} cells, header has {len(header)}")
            continue
        cells = dict(zip(header, (c.strip() for c in row)))
        name, group = cells["name"], cells["group"]
        if name in seen:
            problems.append(f"{where}: name: duplicate joint {name!r}")
        seen.add(name)
        if group not in GROUP_SIZES:
            problems.append(f"{where}: group: {group!r} is not one of {', '.join(GROUP_SIZES)}")
        degradable = _parse_bool(cells["degradable"])
        if degradable is None:
            problems.append(f"{where}: degradable: {cells['degradable']!r} is not true/false")
        numbers: dict[str, float] = {}
        for key, text in cells.items():
            if key in ("name", "group", "degradable"):
                continue
            try:
                value = float(text)
            except ValueError:
                problems.append(f"{where}: {key}: {text!r} is not a number")
                continue
            if not np.isfinite(value):
                problems.append(f"{where}: {key}: {text!r} is not finite")
            numbers[key] = value
        if any(k not in numbers for k in REQUIRED_PLANT):
            continue
        lo, hi, rest = numbers["theta_min"], numbers["theta_max"], numbers["theta0"]
        if not lo < hi:
            problems.append(f"{where}: theta_min/theta_max: need theta_min < theta_max, got "
                            f"{lo} and {hi}")
        elif not lo <= rest <= hi:
            problems.append(f"{where}: theta0: {rest} outside [{lo}, {hi}]")
        if numbers["linear"] not in (0.0, 1.0):
            problems.append(f"{where}: linear: must be 0 or 1, got {numbers['linear']}")
        for key in ("r", "A_a", "Q_rated"):
            if numbers[key] <= 0:
                problems.append(f"{where}: {key}: must be > 0, got {numbers[key]}")
        if problems:
            continue
        plant = {k: v for k, v in numbers.items() if k not in VALVE_PARAMETERS}
        joints.append(Joint(
            name=name, group=group, lower=lo, upper=hi, rest=rest,
            rate_max=rated_speed(plant["Q_rated"], plant["A_a"],
                                 1.0 if plant["linear"] else plant["r"],
                                 **{k: plant[k] for k in ("p_s", "dp_rated") if k in plant}),
            degradable=bool(degradable), plant=MappingProxyType(plant),
            valve=MappingProxyType({k: numbers[k] for k in VALVE_PARAMETERS})))
    if problems:
        raise JointTableError(f"{len(problems)} problem(s) in the joint table:\n  "
                              + "\n  ".join(problems))
    return Robot(joints=tuple(joints), source=path)


def worn(joints: Sequence[Joint], factor: float = 0.25) -> dict[str, float]:
    """K_theta per joint after wear: cut by ``factor`` on the degradable joints.

    Parameters
    ----------
    joints : sequence of Joint
        The robot's joints.
    factor : float
        Multiplier on K_theta of degradable joints, 1 (a quarter in seed 000,
        section V-A).

    Returns
    -------
    dict of str to float
        K_theta, 1/rad (1/m for linear joints), by joint name.

    Examples
    --------
    >>> robot = load_robot()
    >>> k = worn(robot)
    >>> k["l_elbow_bend"] == robot["l_elbow_bend"].valve["K_theta"] / 4
    True
    """
    if not factor > 0:
        raise ValueError(f"wear factor must be > 0, got {factor}")
    return {j.name: j.valve["K_theta"] * (factor if j.degradable else 1.0) for j in joints}
