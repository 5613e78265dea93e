"""Continuous signal sources and a gain (the connectors: :mod:`hydroflex.components.control.interfaces`).

These are continuous-time components a :class:`~hydroflex.core.System` contains: their
outputs are expressions of model :data:`~hydroflex.core.time`, evaluated by the integrator
at every step and exported into FMUs with the rest of the equations.  (The sampled blocks of
a discrete :class:`hydroflex.discrete.Controller` are in :mod:`.blocks`; the continuous
blocks -- PID, lag, limiters -- in :mod:`.continuous`.)

Discontinuities.  A jump inside the equations is not an event the integrators know of (only
model *inputs* given as tables restart the solver at their breakpoints), so a stepped source
here rises over a stated short time ``t_rise`` [s] by the C1 cubic 3u^2 - 2u^3
(:func:`hydroflex.smooth.cubic_step`): the step-size control then resolves the edge like any
fast transient.  The smoothed step equals the ideal one delayed by t_rise/2 to first order;
for a response with time constant T >> t_rise the difference is at most height*t_rise/(2T).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from hydroflex.core import Component, ModelError, Param, VarInstance, time
from hydroflex.smooth import cubic_step

from .interfaces import RealInput, RealOutput

__all__ = ["Constant", "Gain", "Ramp", "Step", "Sine", "Pulse", "TimeTable"]


class Constant(Component):
    """Constant signal.  Connectors: y (output)."""

    y = RealOutput()
    k = Param(1.0, doc="output value")

    def equations(self):
        yield self.y.u == self.k


class Gain(Component):
    """y = k*u.  Connectors: u (input), y (output)."""

    u = RealInput()
    y = RealOutput()
    k = Param(1.0, doc="gain")

    def equations(self):
        yield self.y.u == self.k * self.u.u


class Ramp(Component):
    """Ramp from offset to offset + height between t_start and t_start + duration."""

    y = RealOutput()
    offset = Param(0.0, doc="value before the ramp")
    height = Param(1.0, doc="change over the ramp")
    t_start = Param(0.0, unit="s", doc="ramp start time")
    duration = Param(1.0, unit="s", min=1e-9, doc="ramp duration")

    def equations(self):
        s = ca.fmin(ca.fmax((time - self.t_start) / self.duration, 0), 1)
        yield self.y.u == self.offset + self.height * s


class Step(Component):
    """Step of ``height`` at ``t_start``, rising over ``t_rise`` (module docstring):

    y = offset + height * cubic_step((time - t_start)/t_rise)

    (y = offset before t_start, offset + height from t_start + t_rise on, C1 in between;
    Modelica.Blocks.Sources.Step with its jump smoothed).  Connectors: y (output).
    """

    y = RealOutput()
    offset = Param(0.0, doc="value before the step")
    height = Param(1.0, doc="size of the step")
    t_start = Param(0.0, unit="s", doc="time the step starts rising")
    t_rise = Param(1e-3, unit="s", min=1e-9, doc="rise time of the smoothed step")

    def equations(self):
        yield self.y.u == self.offset + self.height * cubic_step((time - self.t_start) / self.t_rise)


class Sine(Component):
    """Sine wave from ``t_start`` on:

    y = offset + amplitude * sin(2*pi*f*(time - t_start) + phase)   for time >= t_start,
    y = offset + amplitude * sin(phase)                              before

    (Modelica.Blocks.Sources.Sine; held at its start value before t_start, so it is
    continuous).  Connectors: y (output).
    """

    y = RealOutput()
    amplitude = Param(1.0, doc="amplitude")
    f = Param(1.0, unit="Hz", min=0, doc="frequency")
    phase = Param(0.0, unit="rad", doc="phase at t_start")
    offset = Param(0.0, doc="offset")
    t_start = Param(0.0, unit="s", doc="start time")

    def equations(self):
        tau = ca.fmax(time - self.t_start, 0)
        yield self.y.u == self.offset + self.amplitude * ca.sin(2 * math.pi * self.f * tau
                                                                 + self.phase)


class Pulse(Component):
    """Periodic pulse train from ``t_start`` on: ``amplitude`` during the first ``width`` of
    every ``period``, 0 otherwise (plus offset), each edge smoothed over t_rise:

    phi = fmod(max(time - t_start, 0), period)                      [s] time in the period
    y = offset + amplitude * (cubic_step(phi/t_rise) - cubic_step((phi - width)/t_rise))

    (Modelica.Blocks.Sources.Pulse with its width in seconds; width + t_rise < period keeps
    the pulses apart, checked at compile time is not possible for swept values: choose them
    so).  Connectors: y (output).
    """

    y = RealOutput()
    amplitude = Param(1.0, doc="pulse height")
    period = Param(1.0, unit="s", min=1e-9, doc="period")
    width = Param(0.5, unit="s", min=0, doc="pulse duration in each period")
    offset = Param(0.0, doc="value between the pulses")
    t_start = Param(0.0, unit="s", doc="start of the first pulse")
    t_rise = Param(1e-3, unit="s", min=1e-9, doc="rise (and fall) time of each edge")

    def equations(self):
        phi = ca.fmod(ca.fmax(time - self.t_start, 0), self.period)
        pulse = cubic_step(phi / self.t_rise) - cubic_step((phi - self.width) / self.t_rise)
        yield self.y.u == self.offset + self.amplitude * pulse


class TimeTable(Component):
    """A signal from a table of (time, value) points, held constant before the first and
    after the last point.

    ``TimeTable(times=[t_0, ..., t_n-1], values=[y_0, ..., y_n-1], interpolation="linear")``:
    every point becomes two parameters, ``t_k`` [s] and ``y_k`` (changeable at simulate time
    like any other; the number of points is fixed when the component is made).

    - "linear": ``y = y_0 + sum_k (s_k - s_k-1) * max(time - t_k, 0)``, ``s_k`` the slope of
      segment k (``s_-1 = s_n-1 = 0``): linear interpolation between the points, exact, kinks
      only;
    - "hold" (zero-order hold): y = y_0 + sum_k>=1 (y_k - y_k-1) * cubic_step((time - t_k)/
      t_rise): each value from its time on, the jumps smoothed over t_rise (module docstring).

    The times must increase strictly (and, for "hold", be at least t_rise apart).  The
    expression grows with the points: for long measured tables (thousands of points) drive
    a *model input* with ``simulate(inputs=...)`` instead, which also restarts the solver at
    each breakpoint.  Connectors: y (output).
    """

    y = RealOutput()
    t_rise = Param(1e-3, unit="s", min=1e-9, doc="rise time of each jump (interpolation 'hold')")

    def __init__(self, name=None, *, times, values, interpolation="linear", unit="1", **kw):
        super().__init__(name, **kw)
        label = f"TimeTable {name or ''}".rstrip()
        t = np.asarray(times, float).reshape(-1)
        y = np.asarray(values, float).reshape(-1)
        if interpolation not in ("linear", "hold"):
            raise ModelError(f"{label}: interpolation {interpolation!r} is not 'linear' or 'hold'")
        if t.size < 1 or t.size != y.size:
            raise ModelError(f"{label}: times and values need the same number of points (at "
                             f"least one), got {t.size} and {y.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ModelError(f"{label}: times and values must be finite numbers")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise ModelError(f"{label}: times must increase strictly; t_{k + 1} = {t[k + 1]:g} "
                             f"s follows t_{k} = {t[k]:g} s")
        rise = self._decls["t_rise"].value
        if interpolation == "hold" and t.size > 1 and np.min(np.diff(t)) < rise:
            raise ModelError(f"{label}: points {np.min(np.diff(t)):g} s apart are closer than "
                             f"t_rise = {rise:g} s; give a smaller t_rise")
        self.__dict__["_interpolation"] = interpolation
        self.__dict__["_points"] = t.size
        for k in range(t.size):
            for key, val, decl in ((f"t_{k}", t[k], Param(0.0, unit="s", doc=f"time of point {k}")),
                                   (f"y_{k}", y[k], Param(0.0, unit=unit, doc=f"value at t_{k}"))):
                decl.name = key
                var = VarInstance(self, key, decl)
                var.set(val)
                self._decls[key] = var

    def equations(self):
        n = self._points
        t = [self._decls[f"t_{k}"].sym for k in range(n)]
        y = [self._decls[f"y_{k}"].sym for k in range(n)]
        out = y[0]
        if self._interpolation == "linear":
            slopes = [(y[k + 1] - y[k]) / (t[k + 1] - t[k]) for k in range(n - 1)] + [0]
            prev = 0
            for k in range(n):
                out = out + (slopes[k] - prev) * ca.fmax(time - t[k], 0)
                prev = slopes[k]
        else:
            for k in range(1, n):
                out = out + (y[k] - y[k - 1]) * cubic_step((time - t[k]) / self.t_rise)
        yield self.y.u == out
