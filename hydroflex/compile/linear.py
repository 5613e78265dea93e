"""Pass 5b, linear blocks: the solution of a linear BLT block as expressions.

A small block (at most ``max_linear_block`` unknowns) by symbolic Gaussian elimination with
pivots chosen at the start values; a large one (a multibody chain's accelerations and
constraint forces) by the sparse LU of :mod:`hydroflex.eliminate`
(``linear_blocks="eliminate"``), or left to the solver (None: ``"solver"``, a block singular
at the start values, or one that ``"auto"`` weighs as cheaper in the solver).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..core import time
from ..eliminate import BlockEstimate, EliminationError, sparse_lu_solve
from .base import Options, Solved


def solve_linear_block(sv: Solved, options: Options, res, J, v, bcols, eliminated):
    """The unknowns ``v`` (indices ``bcols`` in V) of the linear block ``res(v) = J v + r0
    = 0`` as expressions, or None where the solver keeps a large block (the reason appended
    to ``eliminated``; an eliminated block's pivots and figures go to ``sv``)."""
    if len(bcols) <= options.max_linear_block:
        r0 = ca.substitute(res, v, ca.DM.zeros(v.numel()))
        return -r0 / J if len(bcols) == 1 else _solve_linear(sv, J, -r0)
    return _eliminate_block(sv, options, J, res, v, bcols, eliminated)


def _start_value(sv: Solved, expr):
    """Numeric value of an expression at the start values (variables) and parameters."""
    syms = [s for s in ca.symvar(expr)]
    vals = [sv.flat.by_sym[s.name()].start if s.name() in sv.flat.by_sym else 0.0
            for s in syms]
    return np.asarray(ca.Function("v", [ca.vertcat(*syms)], [ca.densify(expr)])(vals)) \
        if syms else np.asarray(ca.DM(expr))


def _solve_linear(sv: Solved, J, b):
    """x with J x = b, by symbolic Gaussian elimination whose row pivots are chosen by
    partial pivoting on J at the start values (a symbolic QR without pivoting loses all
    digits on blocks mixing compliances of 1e-13 with ones)."""
    n = J.shape[0]
    A = [[J[i, j] for j in range(n)] for i in range(n)]
    rhs = [b[i] for i in range(n)]
    An = np.array(_start_value(sv, J), dtype=float)
    for k in range(n):
        piv = k + int(np.argmax(np.abs(An[k:, k])))
        A[k], A[piv] = A[piv], A[k]
        rhs[k], rhs[piv] = rhs[piv], rhs[k]
        An[[k, piv]] = An[[piv, k]]
        for i in range(k + 1, n):
            if An[i, k] == 0 and A[i][k].is_zero():
                continue
            f = A[i][k] / A[k][k]
            fn = An[i, k] / An[k, k] if An[k, k] != 0 else 0.0
            for j in range(k, n):
                A[i][j] = A[i][j] - f * A[k][j]
            An[i, k:] -= fn * An[k, k:]
            rhs[i] = rhs[i] - f * rhs[k]
    x = [None] * n
    for i in reversed(range(n)):
        acc = rhs[i]
        for j in range(i + 1, n):
            if not A[i][j].is_zero():
                acc = acc - A[i][j] * x[j]
        x[i] = acc / A[i][i]
    return ca.vertcat(*x)


def _eliminate_block(sv: Solved, options: Options, J, res, v, bcols, eliminated):
    """The solution of the large linear block ``res(v) = J v + r0 = 0`` as expressions
    (sparse LU, :func:`~hydroflex.eliminate.sparse_lu_solve`), or None where it is singular
    at the start values or ``linear_blocks="auto"`` leaves it to the solver (then the
    solver keeps it)."""
    r0 = ca.substitute(res, v, ca.DM.zeros(v.numel()))
    Jn = np.array(_start_value(sv, J), dtype=float)
    const = np.zeros(J.shape, dtype=bool)
    rr, cc = J.sparsity().get_triplet()
    if options.reference:
        unknown = {fv.sym.name() for fv in sv.V} | {fv.sym.name() for fv in sv.flat.inputs}
        for r, c, e in zip(rr, cc, J.nonzeros()):
            const[r, c] = not ca.depends_on(e, time) and \
                not any(s.name() in unknown for s in ca.symvar(e))
    else:
        # an entry is constant unless it depends on time, a variable or an input: one
        # structural Jacobian of all entries
        varying = ca.vertcat(time, *[fv.sym for fv in sv.V + sv.flat.inputs])
        dep = set(ca.jacobian_sparsity(J.nz[:], varying).get_triplet()[0])
        for m, (r, c) in enumerate(zip(rr, cc)):
            const[r, c] = m not in dep
    first = sv.V[bcols[0]].path
    try:
        sol, st = sparse_lu_solve(J, -r0, Jn, const_mask=const, batched=not options.reference)
    except EliminationError as err:
        eliminated.append(f"kept for the solver (block with {first}): {err}")
        if options.linear_blocks == "auto":
            sv.block_choices.append({"block": first, "n": len(bcols),
                                       "choice": "solver", "singular": True})
        return None
    how = ""
    if options.linear_blocks == "auto":
        est = _block_estimate(sv, res, v, bcols, st.operations)
        sv.block_choices.append({"block": first,
                                   "unknowns": [sv.V[j].path for j in bcols],
                                   "n": est.n, "reads": est.reads,
                                   "rows": est.rows, "operations": est.operations,
                                   "work_per_unknown": est.work_per_unknown,
                                   "choice": est.choice})
        if est.choice == "solver":
            eliminated.append(f"kept for the solver (block with {first}): "
                              f"{est.describe()}")
            return None
        how = f"; {est.describe()}"
    eliminated.append(f"eliminated (block with {first}): {st.describe()}{how}")
    sv.elimination_stats.append(st)
    for j, ratio, ratio0 in st.pivot_ratios:
        sv.pivot_names.append((first, sv.V[bcols[j]].path, ratio0))
        sv.pivot_exprs.append(ratio)
    return sol


def _block_estimate(sv: Solved, res, v, bcols, operations) -> BlockEstimate:
    """The figures of :class:`~hydroflex.eliminate.BlockEstimate` for the block ``res(v)``:
    ``reads`` from its equations with the blocks before it substituted (they read states
    and the algebraics left implicit before it); ``rows``: the state derivatives among
    the variables that depend on the block, itself included (the BLT successors reached
    from its variables through the equations that read them)."""
    own = {s.name() for s in ca.symvar(v)}
    unknowns = {fv.sym.name() for fv in sv.V}
    reads = {s.name() for s in ca.symvar(res)} & unknowns - own
    if sv.readers is None:
        readers: dict[int, list[int]] = {}
        for j in sv.unknowns:
            for k in sv.inc[sv.eq_of[j]]:
                readers.setdefault(k, []).append(j)     # j's equation reads k
        sv.readers = readers
    reached, stack = set(bcols), list(bcols)
    while stack:
        for j in sv.readers.get(stack.pop(), ()):
            if j not in reached:
                reached.add(j)
                stack.append(j)
    derivatives = {sv.A[j] for j in sv.states}
    return BlockEstimate(n=len(bcols), reads=len(reads), rows=len(reached & derivatives),
                         operations=operations)

