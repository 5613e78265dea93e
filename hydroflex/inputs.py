"""Model inputs over a time grid: a constant, a table ``(times, values)`` interpolated linearly
(repeat a time for a step), ``{"t": ..., "v": ..., "hold": True}`` for a piecewise-constant
table, or a callable ``f(t)``; between grid points the integrator sees each input as the
straight line between its values there (:class:`InputProfile`)."""
from __future__ import annotations

import warnings

import numpy as np

from .compile import CompiledModel
from .core import ModelError


class InputWarning(UserWarning):
    """A model input (a signal input left unconnected) was not given and keeps its start value."""


def warn_missing_inputs(model, inputs, stacklevel=3):
    """Warn once per model and input about the inputs that ``inputs`` does not give: an
    unconnected signal input (a Pump's V_cmd) otherwise silently stays at its start value."""
    warned = model.cache.setdefault("warned_inputs", set())
    missing = [fv for fv in model.inputs if fv.path not in (inputs or {}) and fv.path not in warned]
    if missing:
        warned.update(fv.path for fv in missing)
        warnings.warn(f"model {model.name!r}: no value given for the input(s) "
                      + ", ".join(f"{fv.path} (held at {fv.start:g}"
                                  + (f" {fv.unit})" if fv.unit != "1" else ")")
                                  for fv in missing[:8])
                      + (f" and {len(missing) - 8} more" if len(missing) > 8 else "")
                      + "; these are signal inputs left unconnected: connect them to a source "
                      "(e.g. Constant) or pass inputs={path: value or table}", InputWarning,
                      stacklevel=stacklevel)


def input_table(path, spec, grid):
    """Values of one input at the grid points: (left limits, right limits)."""
    if callable(spec):
        v = np.array([float(spec(t)) for t in grid])
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ModelError(f"input {path}: its function gave {v[bad[0]]} at t = "
                             f"{grid[bad[0]]:g} s; inputs must be finite")
        return v, v
    if np.isscalar(spec):
        v = np.full(grid.size, float(spec))
        if not np.isfinite(float(spec)):
            raise ModelError(f"input {path}: {float(spec)} is not a finite number")
        return v, v
    hold = False
    if isinstance(spec, dict):
        hold = bool(spec.get("hold", False))
        t, v = spec["t"], spec["v"]
    else:
        t, v = spec
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    if t.ndim != 1 or t.shape != v.shape or t.size == 0:
        raise ModelError(f"input {path}: expected equally long increasing time and value arrays")
    for name, a in (("time", t), ("value", v)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ModelError(f"input {path}: row {bad[0]} of its table has the {name} "
                             f"{a[bad[0]]}; times and values must be finite")
    if np.any(np.diff(t) < 0):
        raise ModelError(f"input {path}: expected equally long increasing time and value arrays")
    if hold:
        idx = np.searchsorted(t, grid, side="right") - 1
        right = v[np.clip(idx, 0, None)]
        idx_l = np.searchsorted(t, grid, side="left") - 1
        left = v[np.clip(idx_l, 0, None)]
        return left, right
    # linear; a repeated time is a step: the left limit takes the first, the right the last
    return interp_limit(t, v, grid, "left"), interp_limit(t, v, grid, "right")


def interp_limit(t, v, g, side):
    """Linear interpolation of the table (t, v) at g, one-sided at repeated times."""
    if t.size == 1:
        return np.full(g.size, v[0])
    if side == "right":
        i = np.clip(np.searchsorted(t, g, side="right") - 1, 0, t.size - 2)
    else:
        i = np.clip(np.searchsorted(t, g, side="left"), 1, t.size - 1) - 1
    t0, t1, v0, v1 = t[i], t[i + 1], v[i], v[i + 1]
    w = np.clip((g - t0) / np.where(t1 > t0, t1 - t0, 1.0), 0.0, 1.0)
    return np.where(t1 > t0, v0 + w * (v1 - v0), v1 if side == "left" else v0)


def input_jumps(model, inputs, grid):
    """Boolean (n_inputs, n_points): where an input jumps (left and right limits differ)."""
    if not model.inputs:
        return np.zeros((0, grid.size), bool)
    inputs = inputs or {}
    out = []
    for fv in model.inputs:
        left, right = input_table(fv.path, inputs.get(fv.path, fv.start), grid)
        out.append(left != right)
    return np.array(out)


def input_profile(model: CompiledModel, inputs: dict | None, grid: np.ndarray):
    """Per-interval input line coefficients: (u at points, u0 per interval, slope per interval)."""
    inputs = dict(inputs or {})
    names = [fv.path for fv in model.inputs]
    unknown = set(inputs) - set(names)
    if unknown:
        raise ModelError(f"model {model.name!r} has no input {sorted(unknown)[0]!r}; its inputs "
                         f"are {names}")
    n = grid.size
    left = np.zeros((len(names), n))
    right = np.zeros((len(names), n))
    for k, fv in enumerate(model.inputs):
        spec = inputs.get(fv.path, fv.start)
        left[k], right[k] = input_table(fv.path, spec, grid)
    dt = np.diff(grid)
    u0 = right[:, :-1]
    slope = (left[:, 1:] - right[:, :-1]) / dt if n > 1 else np.zeros((len(names), 0))
    return right, u0, slope
