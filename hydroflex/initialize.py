"""Consistent initialisation of a compiled model (solved once, by a damped Gauss-Newton).

Two modes:

``"start"``   the variables whose start value the user gave are held; every state that these
              do not determine keeps its declared start; the algebraic equations are solved.
``"steady"``  static equilibrium: all state derivatives are zero (velocities zero, pressures
              that hold the load, springs preloaded); only the variables in ``fix`` are held.
              Where the equilibrium leaves a direction free (a closed chamber, say), the
              solution nearest to the start values is taken.

The unknowns are scaled by their nominal values and every equation by its Jacobian row norm,
so a residual below ``tol`` means "consistent to ``tol`` of each variable's scale".
"""
from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.optimize import least_squares

from . import graph
from .core import ModelError


class InitializationError(ModelError):
    """No consistent initial point was found (names the equations that stay violated)."""


def _var_index(model):
    return {fv.path: k for k, fv in enumerate(model.variables)}


def initial_point(model, p, u0, t0=0.0, *, mode="start", start=None, fix=None, tol=1e-8):
    """Return (x0, z0, info) consistent with ``model``'s equations at time t0.

    ``start``: {path: value} extra start values (held in mode "start", guesses in "steady");
    ``fix``: {path: value} values held in mode "steady".
    """
    if mode not in ("start", "steady"):
        raise ModelError(f"init must be 'start' or 'steady', not {mode!r}")
    start = dict(start or {})
    fix = dict(fix or {})
    index = _var_index(model)
    for path in list(start) + list(fix):
        if path not in index:
            raise ModelError(f"model {model.name!r} has no variable {path!r} to initialise")
    nx, nz = model.x.numel(), model.z.numel()
    sx = np.array([fv.scale for fv in model.states])
    sz = np.array([fv.scale for fv in model.algebraics])
    guess_x = np.array([start.get(fv.path, fv.start) for fv in model.states], float)
    guess_z = np.array([start.get(fv.path, fv.start) for fv in model.algebraics], float)
    w = ca.SX.sym("w", nx + nz)
    x = w[:nx] * sx if nx else ca.SX(0, 1)
    z = w[nx:] * sz if nz else ca.SX(0, 1)
    subst = lambda e: ca.substitute(e, ca.vertcat(model.x, model.z), ca.vertcat(x, z))
    values = subst(model.var_exprs)

    rows, labels = [], []
    if nz:
        rows.append(subst(model.alg))
        labels += [eq.describe() for eq in model.residual_eqs]
    held = {}
    if mode == "start":
        held = {fv.path: fv.start for fv in model.variables if fv.start_given}
        held.update(start)
    held.update(fix)
    for path, val in held.items():
        scale = model.variables[index[path]].scale
        rows.append((values[index[path]] - val) / scale)
        labels.append(f"start value {path} = {val:g}")
    if mode == "steady":
        rows.append(subst(model.ode) / sx)
        labels += [f"der({fv.path}) = 0" for fv in model.states]
    else:
        # hold every state that the given start values leave undetermined at its start
        sofar = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        sp = ca.jacobian(sofar, w).sparsity() if sofar.numel() else None
        inc = [set() for _ in range(sofar.numel())]
        if sp is not None:
            for r, c in zip(*sp.get_triplet()):
                inc[r].add(c)
        mc, _ = graph.max_matching(inc, len(inc))
        for k, fv in enumerate(model.states):
            if k not in mc:
                rows.append((x[k] - guess_x[k]) / sx[k])
                labels.append(f"state {fv.path} held at its start {guess_x[k]:g}")
    g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    pu = ca.vertcat(model.p, model.u)
    g = ca.substitute(g, ca.vertcat(model.t, pu), ca.vertcat(t0, ca.DM(np.r_[p, u0])))
    fun = ca.Function("init_res", [w], [g])
    jac = ca.Function("init_jac", [w], [ca.jacobian(g, w)])
    w0 = np.r_[guess_x / sx if nx else [], guess_z / sz if nz else []]
    w0 = np.asarray(w0, float)
    if w0.size == 0:
        return np.zeros(0), np.zeros(0), {"residual": 0.0, "nfev": 0}

    J0 = np.asarray(jac(w0))
    row_scale = 1.0 / np.maximum(np.abs(J0).max(axis=1), 1e-12) if J0.size else np.ones(0)
    lam = 1e-7                          # pull toward the guess along free directions
    r = lambda v: np.r_[row_scale * np.asarray(fun(v)).ravel(), lam * (v - w0)]
    jr = lambda v: np.vstack([row_scale[:, None] * np.asarray(jac(v)), lam * np.eye(v.size)])
    if not np.all(np.isfinite(r(w0))):
        bad = [labels[k] for k, v in enumerate(np.asarray(fun(w0)).ravel()) if not np.isfinite(v)]
        raise InitializationError("initial equations are not finite at the start values: "
                                  + "; ".join(bad[:6]))
    sol = least_squares(r, w0, jac=jr, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                        max_nfev=400)
    res = row_scale * np.asarray(fun(sol.x)).ravel()
    worst = np.argsort(-np.abs(res))[:6]
    if not np.all(np.isfinite(res)) or np.max(np.abs(res)) > tol:
        lines = [f"    {labels[k]}  (scaled residual {res[k]:.3g})" for k in worst
                 if not abs(res[k]) <= tol]
        raise InitializationError(f"model {model.name!r}: no consistent initial point "
                                  f"({mode!r} mode); these equations stay violated:\n"
                                  + "\n".join(lines))
    x0 = sol.x[:nx] * sx
    z0 = sol.x[nx:] * sz
    return x0, z0, {"residual": float(np.max(np.abs(res))) if res.size else 0.0,
                    "nfev": int(sol.nfev), "mode": mode}
