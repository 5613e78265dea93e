"""SI unit strings -> FMI ``<Unit>`` definitions (BaseUnit exponents, factor, display units).

A unit string is ``"1"`` or ``num[/den]``, each side a ``.``-separated product of symbols with an
optional integer exponent: ``"Pa"``, ``"m^3/s"``, ``"N.s/m"``, ``"kg/m^3"``, ``"1/s"``.
"""
from __future__ import annotations

import math
import re

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# symbol -> (exponents over BASE, factor to SI)
SYMBOLS: dict[str, tuple[tuple[int, ...], float]] = {
    "kg": ((1, 0, 0, 0, 0, 0, 0, 0), 1.0),
    "m": ((0, 1, 0, 0, 0, 0, 0, 0), 1.0),
    "s": ((0, 0, 1, 0, 0, 0, 0, 0), 1.0),
    "A": ((0, 0, 0, 1, 0, 0, 0, 0), 1.0),
    "K": ((0, 0, 0, 0, 1, 0, 0, 0), 1.0),
    "mol": ((0, 0, 0, 0, 0, 1, 0, 0), 1.0),
    "cd": ((0, 0, 0, 0, 0, 0, 1, 0), 1.0),
    "rad": ((0, 0, 0, 0, 0, 0, 0, 1), 1.0),
    "N": ((1, 1, -2, 0, 0, 0, 0, 0), 1.0),
    "Pa": ((1, -1, -2, 0, 0, 0, 0, 0), 1.0),
    "J": ((1, 2, -2, 0, 0, 0, 0, 0), 1.0),
    "W": ((1, 2, -3, 0, 0, 0, 0, 0), 1.0),
    "V": ((1, 2, -3, -1, 0, 0, 0, 0), 1.0),
    "Hz": ((0, 0, -1, 0, 0, 0, 0, 0), 1.0),
    "g": ((1, 0, 0, 0, 0, 0, 0, 0), 1e-3),
    "bar": ((1, -1, -2, 0, 0, 0, 0, 0), 1e5),
    "l": ((0, 3, 0, 0, 0, 0, 0, 0), 1e-3),
    "min": ((0, 0, 1, 0, 0, 0, 0, 0), 60.0),
    "deg": ((0, 0, 0, 0, 0, 0, 0, 1), math.pi / 180),
    "rev": ((0, 0, 0, 0, 0, 0, 0, 1), 2 * math.pi),       # a revolution: 2 pi rad
}

# display units offered for a unit (name, factor: display = factor * value)
DISPLAY = {
    "Pa": [("bar", 1e-5), ("MPa", 1e-6)],
    "m": [("mm", 1e3)],
    "m/s": [("mm/s", 1e3)],
    "m^3/s": [("l/min", 6e4)],
    "rad": [("deg", 180 / math.pi)],
    "rad/s": [("rpm", 30 / math.pi)],
    "rev/s": [("rpm", 60.0)],
}

_FACTOR = re.compile(r"^([A-Za-z]+)(?:\^(-?\d+))?$")


def parse_unit(unit: str) -> tuple[dict[str, int], float]:
    """Return ({base: exponent} without zeros, factor to SI) of a unit string; ValueError if unknown."""
    if not unit or unit.count("/") > 1:
        raise ValueError(f"malformed unit {unit!r}")
    exps = [0] * len(BASE)
    factor = 1.0
    for sign, side in zip((1, -1), unit.split("/")):
        for token in side.split("."):
            if token == "1":
                continue
            match = _FACTOR.match(token)
            if not match or match.group(1) not in SYMBOLS:
                raise ValueError(f"unknown unit symbol {token!r} in {unit!r} (known: {', '.join(SYMBOLS)})")
            base, f = SYMBOLS[match.group(1)]
            power = sign * int(match.group(2) or 1)
            exps = [e + power * b for e, b in zip(exps, base)]
            factor *= f ** power
    return {b: e for b, e in zip(BASE, exps) if e}, factor


def derivative_unit(unit: str) -> str:
    """Unit of the time derivative: "m" -> "m/s", "m/s" -> "m/s^2", "m^3" -> "m^3/s", "1" -> "1/s"."""
    if "/" not in unit:
        return f"{unit}/s"
    num, den = unit.split("/")
    tokens = den.split(".")
    for i, token in enumerate(tokens):
        match = _FACTOR.match(token)
        if match and match.group(1) == "s":
            tokens[i] = f"s^{int(match.group(2) or 1) + 1}"
            return f"{num}/{'.'.join(tokens)}"
    return f"{num}/{den}.s"


# ----------------------------------------------------------------------------- angles
HALF_TURN = {"rad": math.pi, "deg": 180.0}
"""Half a turn in each angle unit: angles are shown in (-half, half]."""


def is_angle(unit: str) -> bool:
    """An angle (``rad``, ``deg``), not a rate of one."""
    return unit in HALF_TURN


def wrap_angle(value, unit: str = "rad"):
    """``value`` (a number or array of angles in ``unit``) wrapped into (-pi, pi] rad or
    (-180, 180] deg, for display: 1470 deg -> 30 deg, -180 deg -> 180 deg.  Results keep the
    continuous angle; only what is shown is wrapped."""
    half = HALF_TURN[unit]
    return half - (half - value) % (2 * half)


def format_value(value: float, unit: str) -> str:
    """``value`` [unit] as text; an angle wrapped and in degrees too, with its turns:
    ``25.66 rad`` -> ``0.5236 rad (30 deg; 25.66 unwrapped, +4 turns)``."""
    if not is_angle(unit):
        return f"{value:g} [{unit}]"
    w = float(wrap_angle(value, unit))
    deg = w if unit == "deg" else math.degrees(w)
    text = f"{w:.6g} [{unit}]" + ("" if unit == "deg" else f" ({deg:.6g} deg)")
    turns = round((value - w) / (2 * HALF_TURN[unit]))
    if turns:
        text += f" wrapped from {value:g} ({turns:+d} turns)"
    return text
