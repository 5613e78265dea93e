"""Pass 4, states: static state selection (dummy derivatives) on the index-reduced model,
matched where the equations' Jacobian is nonzero at the start values (the structure alone if
it is singular there)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from .. import graph
from ..core import time
from .base import IndexReduced, StatesSelected, StructureError, extend


def _numeric_incidence(ir: IndexReduced):
    """The incidence without the entries that vanish at the start values (with the
    parameter values): states and pivots are chosen where they are nonzero there."""
    if not ir.E:          # nothing left (every equation a constant or an alias)
        return []
    res = ca.vertcat(*[e.res for e in ir.E])
    syms = [fv.sym for fv in ir.V] + [fv.sym for fv in ir.flat.params + ir.flat.inputs]
    vals = [fv.start for fv in ir.V] + [fv.start for fv in ir.flat.params + ir.flat.inputs]
    J = ca.Function("J", [ca.vertcat(*syms[:len(ir.V)]), ca.vertcat(*syms[len(ir.V):]),
                          time], [ca.jacobian(res, ca.vertcat(*syms[:len(ir.V)]))])
    Jn = J(vals[:len(ir.V)], vals[len(ir.V):], 0.0)
    inc = [set() for _ in ir.E]
    rows, cols = Jn.sparsity().get_triplet()
    for r, c, v in zip(rows, cols, Jn.nonzeros()):
        if v != 0 and np.isfinite(v):
            inc[r].add(c)
    return inc


def select_states(ir: IndexReduced) -> StatesSelected:
    """The states (static state selection, dummy derivatives): a matroid-greedy choice,
    preferring variables with user-given start values and the model's own states."""
    n_e, n_v = len(ir.E), len(ir.V)
    cand = [j for j in range(n_v) if ir.A[j] >= 0]
    noncand = [j for j in range(n_v) if ir.A[j] < 0]
    n_dummy = n_e - len(noncand)
    for attempt, inc in enumerate((_numeric_incidence(ir), ir.inc)):
        col_inc = {j: set() for j in range(n_v)}
        for i, s in enumerate(inc):
            for j in s:
                col_inc[j].add(i)
        mrow, mcol = {}, {}          # row -> col, col -> row
        if all(graph.augment_from_column(j, col_inc, lambda r: True, mcol, mrow)
               for j in noncand):
            break
        if attempt == 0:
            ir.log.append("state selection: singular at the start values; using the "
                            "structure alone (give guesses near the real configuration)")
    else:
        raise StructureError("structurally singular after index reduction")

    # a velocity w with an equation der(p) = w inherits the preference of its position p,
    # so that a position and its own velocity become states together
    partner = {}
    for i, inc in enumerate(ir.inc):
        if len(inc) == 2 and ir.E[i].level == 0:
            d, w = sorted(inc, key=lambda j: -ir.V[j].level)
            if ir.V[d].level == 1 and ir.V[w].level == 0 and \
                    ca.is_linear(ir.E[i].res, ca.vertcat(ir.V[d].sym, ir.V[w].sym)):
                partner[w] = ir.V[d].base

    def preference(j):
        """Sort key, lowest first made a dummy: second and higher derivatives, then no
        user-fixed start value, then lower declared state priority; ties: the variables
        declared later first; a position before its own velocity (der(p) or a w with
        der(p) = w), so that positions and their velocities stay states together."""
        fv = ir.V[j]
        if j in partner:
            pos, order = partner[j], 1
        else:
            pos, order = (fv.base, fv.level) if fv.base >= 0 else (j, fv.level)
        pv = ir.V[pos]
        return (order < 2, fv.start_given or pv.start_given,
                max(fv.state_priority, pv.state_priority), -pos, order)
    dummies = []
    for j in sorted(cand, key=preference):
        if len(dummies) == n_dummy:
            break
        if graph.augment_from_column(j, col_inc, lambda r: True, mcol, mrow):
            dummies.append(j)
    if len(dummies) != n_dummy:
        raise StructureError("no consistent choice of states exists (structurally singular "
                             "constraint equations)")
    dset = set(dummies)
    ss = extend(StatesSelected, ir, states=[j for j in cand if j not in dset],
                unknowns=noncand + dummies, eq_of=mcol)           # eq_of: col -> row
    if dummies:
        ir.log.append("state selection: dummy (algebraic) states "
                      + ir.describe_vars(j for j in dummies if ir.V[j].level == 0)
                      + "".join("; dummy derivative " + ir.V[j].path
                                for j in dummies if ir.V[j].level > 0))
    ir.log.append("states: " + ir.describe_vars(ss.states))
    return ss

