"""The checks of numeric options, in one place: each kind of number (a step size, a count, a
probability, an interval) has one function here, used by the Python API and, through
:func:`arg`, as the argparse ``type=`` of the command line's options.

    dt = positive("dt", dt)                          # ModelError("dt = 0 s: ...") otherwise
    s.add_argument("--dt", type=positive_float)       # "argument --dt: 0 is not ..."

A bottom module: it imports nothing of hydroflex but :class:`~hydroflex.core.ModelError`.
"""
from __future__ import annotations

import argparse
import math
import numbers

from .core import ModelError

__all__ = ["positive", "nonnegative", "finite", "whole", "fraction", "interval", "arg",
           "positive_float", "positive_number", "nonnegative_float", "finite_float",
           "positive_int", "nonnegative_int", "relative_tolerance"]


def _number(name, value, unit):
    """``value`` as a float (a bool or a string is not a number); ModelError naming ``name``."""
    try:
        if isinstance(value, (bool, str, bytes)):
            raise TypeError
        return float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number{_in(unit)}, not {value!r}") from None


def _in(unit):
    return f" [{unit}]" if unit else ""


def _show(name, v, unit):
    return f"{name} = {v:g}{' ' + unit if unit else ''}"


def finite(name, value, unit="") -> float:
    """A finite number [unit]."""
    v = _number(name, value, unit)
    if not math.isfinite(v):
        raise ModelError(f"{_show(name, v, unit)}: must be a finite number")
    return v


def positive(name, value, unit="s") -> float:
    """A finite number > 0 [unit] (a step size, a horizon, a sample time)."""
    v = _number(name, value, unit)
    if not (math.isfinite(v) and v > 0):
        raise ModelError(f"{_show(name, v, unit)}: must be a finite number > 0")
    return v


def nonnegative(name, value, unit="s") -> float:
    """A finite number >= 0 [unit]."""
    v = _number(name, value, unit)
    if not (math.isfinite(v) and v >= 0):
        raise ModelError(f"{_show(name, v, unit)}: must be a finite number >= 0")
    return v


def whole(name, value, minimum=1) -> int:
    """A whole number >= ``minimum`` (a count: workers, runs per chunk, samples, iterations);
    a float with a whole value is not taken (3.0 runs is a slip, 3.5 an error)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ModelError(f"{name} must be a whole number >= {minimum}, not {value!r}")
    if value < minimum:
        raise ModelError(f"{name} = {value}: must be a whole number >= {minimum}")
    return int(value)


def fraction(name, value, what="a number") -> float:
    """A number strictly between 0 and 1 (a confidence level, a relative tolerance)."""
    v = _number(name, value, "")
    if not 0 < v < 1:
        raise ModelError(f"{name} = {v:g}: {what} must lie strictly between 0 and 1")
    return v


def interval(name, bounds, unit="") -> tuple[float, float]:
    """``(lo, hi)``: two finite numbers with lo < hi [unit]."""
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a pair (lo, hi), not {bounds!r}") from None
    lo, hi = finite(f"{name}[0] (lo)", lo, unit), finite(f"{name}[1] (hi)", hi, unit)
    if not lo < hi:
        raise ModelError(f"{name} = ({lo:g}, {hi:g}): needs lo < hi")
    return lo, hi


# ----------------------------------------------------------------------------- argparse types
def arg(check, parse=float, expect="a number", **kw):
    """An argparse ``type=`` from a check above: parses the text with ``parse`` and checks it;
    argparse names the option in its message ("argument --dt: ...")."""
    def convert(text):
        try:
            value = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {expect}") from None
        try:
            return check("value", value, **kw)
        except ModelError as err:          # "value = 0 s: must be ..." -> "0 s: must be ..."
            text = str(err)
            for prefix in ("value = ", "value "):
                if text.startswith(prefix):
                    text = text[len(prefix):]
                    break
            raise argparse.ArgumentTypeError(text) from None
    convert.__name__ = check.__name__
    return convert


positive_float = arg(positive)
"""--dt, --t-end, --cs-step: a finite number of seconds > 0."""
positive_number = arg(positive, unit="")
"""--atol: a finite number > 0 (no unit)."""
nonnegative_float = arg(nonnegative)
"""--time: a finite number of seconds >= 0."""
finite_float = arg(finite)
positive_int = arg(whole, int, expect="a whole number")
"""--workers, --chunk, --samples, --keep-every: a whole number >= 1."""
nonnegative_int = arg(whole, int, expect="a whole number", minimum=0)
"""--seed: a whole number >= 0."""
relative_tolerance = arg(fraction, what="the relative tolerance")
"""--rtol: strictly between 0 and 1."""
