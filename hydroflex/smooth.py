"""Smooth, event-free helper functions for component equations (CasADi SX or floats)."""
from __future__ import annotations

import casadi as ca


def reg_root(dp, dp_t):
    """Regularised signed square root: dp / (dp^2 + dp_t^2)^(1/4).

    Equals sign(dp)*sqrt(|dp|) for |dp| >> dp_t and is linear (laminar) through zero, so the
    orifice law has a finite slope at dp = 0 and no event.
    """
    return dp / (dp * dp + dp_t * dp_t) ** 0.25


def smooth_max(a, b, eps):
    """max(a, b) smoothed over a width eps (error at most eps/2, exact far from a = b)."""
    return 0.5 * (a + b + ca.sqrt((a - b) ** 2 + eps * eps))


def smooth_min(a, b, eps):
    """min(a, b) smoothed over a width eps."""
    return 0.5 * (a + b - ca.sqrt((a - b) ** 2 + eps * eps))


def contact(penetration, width):
    """One-sided C1 contact law in [m]: 0 without contact, about ``penetration`` deep inside.

    p^2 / (p + width) for p > 0, exactly 0 otherwise (continuous slope, no event).
    """
    pen = ca.fmax(penetration, 0)
    return pen * pen / (pen + width)


def smooth_step(x, width):
    """0 -> 1 transition centred at x = 0 over about +-width (tanh)."""
    return 0.5 * (1 + ca.tanh(x / width))


def cubic_step(x):
    """0 -> 1 over x in [0, 1], C1: 3u^2 - 2u^3 with u = x clipped to [0, 1] (exactly 0 for
    x <= 0 and 1 for x >= 1, slope 0 at both ends, 1/2 at x = 1/2)."""
    u = ca.fmin(ca.fmax(x, 0), 1)
    return u * u * (3 - 2 * u)


def smooth_clip(x, lo, hi, eps):
    """x limited to [lo, hi], smoothed over eps at both ends."""
    return smooth_min(smooth_max(x, lo, eps), hi, eps)
