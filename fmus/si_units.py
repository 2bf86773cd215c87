"""SI base-unit exponents of the unit strings used in C variable tables.

The FMI ``<BaseUnit>`` element describes a unit by the exponents of the SI
base units (kg, m, s, A, K, mol, cd) plus rad and a factor. Unit strings are
written as in ``ilc_model.h``: factors joined by ``.``, an optional ``/``
followed by the denominator factors, each factor an atom with an optional
integer exponent, e.g. ``"N.m.s/rad"``, ``"m3/s"``, ``"1/s"``, ``"kg.m2"``.
"""
from __future__ import annotations

import re

BASE_NAMES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# atom -> (exponents over BASE_NAMES, factor to SI)
_ATOMS: dict[str, tuple[tuple[int, ...], float]] = {
    "1": ((0, 0, 0, 0, 0, 0, 0, 0), 1.0),
    "kg": ((1, 0, 0, 0, 0, 0, 0, 0), 1.0),
    "m": ((0, 1, 0, 0, 0, 0, 0, 0), 1.0),
    "s": ((0, 0, 1, 0, 0, 0, 0, 0), 1.0),
    "A": ((0, 0, 0, 1, 0, 0, 0, 0), 1.0),
    "K": ((0, 0, 0, 0, 1, 0, 0, 0), 1.0),
    "mol": ((0, 0, 0, 0, 0, 1, 0, 0), 1.0),
    "cd": ((0, 0, 0, 0, 0, 0, 1, 0), 1.0),
    "rad": ((0, 0, 0, 0, 0, 0, 0, 1), 1.0),
    "Hz": ((0, 0, -1, 0, 0, 0, 0, 0), 1.0),
    "N": ((1, 1, -2, 0, 0, 0, 0, 0), 1.0),
    "Pa": ((1, -1, -2, 0, 0, 0, 0, 0), 1.0),
    "J": ((1, 2, -2, 0, 0, 0, 0, 0), 1.0),
    "W": ((1, 2, -3, 0, 0, 0, 0, 0), 1.0),
    "V": ((1, 2, -3, -1, 0, 0, 0, 0), 1.0),
}

_FACTOR = re.compile(r"^([A-Za-z]+|1)(-?\d+)?$")


class UnitError(ValueError):
    """A unit string that is not built from the known SI atoms."""


def base_unit(unit: str) -> dict[str, float]:
    """Exponents of the SI base units (and rad) of a unit string.

    Parameters
    ----------
    unit : str
        Unit string as in the C variable table, e.g. ``"N.m.s/rad"``.

    Returns
    -------
    dict
        Non-zero exponents keyed by base-unit name (``kg m s A K mol cd rad``),
        plus ``"factor"`` if the unit is not coherent SI.

    Raises
    ------
    UnitError
        If an atom is unknown; the message lists the known atoms.

    Examples
    --------
    >>> base_unit("N.m.s/rad")
    {'kg': 1, 'm': 2, 's': -1, 'rad': -1}
    >>> base_unit("1")
    {}
    """
    parts = unit.split("/")
    exps = [0] * len(BASE_NAMES)
    factor = 1.0
    for i, part in enumerate(parts):
        sign = 1 if i == 0 else -1
        for token in part.split("."):
            match = _FACTOR.match(token.strip())
            if not match or match.group(1) not in _ATOMS:
                raise UnitError(
                    f"unit {unit!r}: unknown factor {token!r}; known atoms: {', '.join(_ATOMS)} "
                    "joined by '.' and '/', with integer exponents (e.g. 'm3/s')")
            atom_exps, atom_factor = _ATOMS[match.group(1)]
            power = int(match.group(2)) if match.group(2) else 1
            for k, e in enumerate(atom_exps):
                exps[k] += sign * power * e
            factor *= atom_factor ** (sign * power)
    result: dict[str, float] = {name: e for name, e in zip(BASE_NAMES, exps) if e}
    if factor != 1.0:
        result["factor"] = factor
    return result
