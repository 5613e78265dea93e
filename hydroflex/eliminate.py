"""Symbolic elimination of large linear blocks (``compile_model(linear_blocks="eliminate")``).

A multibody chain leaves one large linear block after BLT: body accelerations, constraint
forces and the frame kinematics, ``J(x) v = b(x)`` with a few nonzeros per row.  Instead of
leaving ``v`` to IDAS, :func:`sparse_lu_solve` solves it in generated code: a sparse Gaussian
elimination on the CasADi SX graph whose pivot sequence is chosen once, at compile time, from
the numeric matrix at the start values:

* Markowitz ordering (fewest ``(row count - 1) * (column count - 1)`` fill-in) keeps the
  eliminated expressions small.  It is tearing in all but name: a kinematic equation
  ``a_b = a_a + alpha x r`` has a unit pivot and no fill, so it is eliminated first, and what
  is left at the end is the small coupled core (the loop-closure forces).
* Threshold partial pivoting: a pivot must be at least ``threshold`` times the largest entry of
  its column at the start values (the blocks mix compliances of 1e-13 with ones; a pivot
  chosen by structure alone loses every digit on them).
* Among admissible pivots of equal cost, one whose coefficient depends on parameters only is
  preferred: it cannot pass through zero as the machine moves.

The SX graph shares subexpressions, so the cost of the solution is the number of elimination
operations (the fill), not the size of a formula tree.

The pivot order is fixed at compile time: a mechanism driven far from the configuration of
its start values could make a chosen pivot small (``hydroflex describe`` prints the smallest
pivot ratio at the start values).  Every run checks it: each pivot whose ratio can change
with the state is kept as an expression (``EliminationStats.pivot_ratios``,
``CompiledModel.pivot_degradations``), evaluated at output points spread over the run, and a
ratio below :data:`PIVOT_WARN_RATIO` raises a :class:`PivotWarning` naming the block and the
pivot variable (and is added to a solver failure's message).  The solver path
(``linear_blocks="solver"``) has no such limit; the tests compare the two on every shipped
model.

``linear_blocks="auto"`` (the default) decides per block, from figures known once its LU is
built (:class:`BlockEstimate`): eliminating the block makes the ODE rows that depend on it
(``rows``: the state derivatives among the variables it reaches in the BLT order) depend on
every unknown it reads (``reads``: an irreducible block's structural inverse is full), so
the Jacobian costs about ``min(rows, reads)`` AD sweeps through the LU's ``operations`` at
each Jacobian update; leaving it to the solver costs the integrator's vector work and
triangular solves on ``n`` more unknowns at every step.  Per step that is about
``0.12 * min(rows, reads) * operations`` (Jacobian updates per step, measured: 0.11-0.14)
against ``~20 * n``, so the block is eliminated while
``min(rows, reads) * operations / n <= AUTO_WORK_PER_UNKNOWN`` (170).  Calibrated on CPU
time, the paths side by side in one process (docs/bench_history.md, three runs): the GBE
cantilever's block gives 67 / 111 / 150 / 189 / 205 / 249 / 293 / 337 at n = 10 / 15 / 20 /
25 / 27 / 30 / 35 / 40 elements, with eliminate / solver CPU time 0.7-0.8, 0.76-1.04,
0.78-0.82 (one run 1.14), 1.03-1.16, 1.22, 1.45-1.63, 1.16-1.19, 2.0-2.7: chains up to 22
elements (166) are eliminated, from 23 (174) on left to the solver, where the two are within
about 15 % of each other; the
loaders' mechanism block gives 111 and their Z-bar block 27 (their closed loop is 1.4-2x
faster eliminated); the double pendulum and the two-link arm 8 and 10.  What it is not:
the Jacobian's nonzeros or the LU fill alone: the eliminated path has fewer of both on every
model measured, the 40-element chain included (3279 and 5659 against 5702 and 15 942); what
the dense rows cost is their evaluation (the chain's eliminated Jacobian takes 331 668 SX
instructions against 24 401), not their count.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import json

import numpy as np

__all__ = ["AUTO_WORK_PER_UNKNOWN", "BlockEstimate", "EliminationError", "EliminationStats",
           "PIVOT_WARN_RATIO", "PivotWarning", "sparse_lu_solve"]

AUTO_WORK_PER_UNKNOWN = 170.0
"""``linear_blocks="auto"`` eliminates a block while its :attr:`BlockEstimate.work_per_unknown`
(Jacobian sweeps x LU operations per unknown it removes) is at most this; above it the solver
keeps the block (see the module docstring for the measurements behind it)."""

PIVOT_WARN_RATIO = 1e-6
"""A run warns (:class:`PivotWarning`) where a fixed pivot falls below this fraction of the
largest entry of its column at an output point.  The pivots were chosen at >= ``threshold``
(0.1) of it; as one falls to a ratio r the eliminated solution's rounding error grows as
about 5e-17 / r relative (measured on the double pendulum against a dense solve of the
solver path's block: 3e-12 at r = 1e-5, 5e-10 at 1e-7, 7e-6 at 1e-11, NaN at 0), so below
1e-6 it exceeds ~1e-10, within reach of the tolerances a run uses."""


class PivotWarning(RuntimeWarning):
    """A pivot of an eliminated linear block degraded during a run (the fixed pivot order
    chosen at the start values no longer suits the configuration)."""


class EliminationError(ValueError):
    """The block is singular at the start values (no admissible pivot)."""


@dataclass
class EliminationStats:
    """What one elimination did: sizes, fill, and the smallest relative pivot."""
    n: int
    nnz: int
    fill: int                 # entries created by the elimination
    operations: int           # multiply-adds in the generated code
    min_pivot_ratio: float    # smallest |pivot| / column max at the start values
    fill_pivots: int          # pivots that created fill (the rest eliminated like tearing)
    # [(column, |pivot| / max |column entry| as SX, its value at the start values)] for the
    # pivots whose ratio can change
    # with the state (a pivot alone in its column, or in a column of parameter-only entries,
    # keeps its start ratio)
    pivot_ratios: list = field(default_factory=list, repr=False)

    def describe(self) -> str:
        return (f"{self.n} unknowns, {self.nnz} nonzeros, sparse LU fill {self.fill}, "
                f"{self.operations} multiply-adds, "
                f"{self.fill_pivots} of {self.n} pivots with fill, "
                f"smallest pivot ratio {self.min_pivot_ratio:.2g}")


@dataclass
class BlockEstimate:
    """The figures ``linear_blocks="auto"`` weighs for one large linear block.

    ``n``: its unknowns (what the solver carries if it keeps the block); ``reads``: the
    distinct unknowns outside it that its equations read (states and earlier algebraics, the
    columns its eliminated solution depends on); ``rows``: the state derivatives that depend
    on it (the ODE rows the elimination makes dense over ``reads``); ``operations``:
    the multiply-adds of its sparse LU (:attr:`EliminationStats.operations`)."""
    n: int
    reads: int
    rows: int
    operations: int

    @property
    def sweeps(self) -> int:
        """AD sweeps the eliminated Jacobian needs (forward per column or reverse per row)."""
        return max(1, min(self.rows, self.reads))

    @property
    def dense_entries(self) -> int:
        """Jacobian nonzeros the elimination makes (``rows x reads``; for the record)."""
        return self.rows * self.reads

    @property
    def work_per_unknown(self) -> float:
        """Estimated Jacobian work of eliminating, per unknown the solver is spared."""
        return self.sweeps * self.operations / self.n

    @property
    def choice(self) -> str:
        """"eliminate" or "solver", by :data:`AUTO_WORK_PER_UNKNOWN`."""
        return "eliminate" if self.work_per_unknown <= AUTO_WORK_PER_UNKNOWN else "solver"

    def describe(self) -> str:
        rel = "<=" if self.choice == "eliminate" else ">"
        return (f"auto chose {self.choice}: min({self.rows} derivative rows, {self.reads} "
                f"unknowns read) x {self.operations} LU operations / {self.n} unknowns = "
                f"{self.work_per_unknown:.0f} {rel} {AUTO_WORK_PER_UNKNOWN:g} "
                f"(dense Jacobian entries if eliminated {self.dense_entries})")


def sparse_lu_solve(J: ca.SX, b: ca.SX, Jn: np.ndarray, *, threshold: float = 0.1,
                    const_mask: np.ndarray | None = None, batched: bool = True):
    """``(v, stats)`` with ``J v = b`` as SX expressions, by sparse Gaussian elimination.

    ``J`` (n x n SX) and ``b`` (n SX) may depend on anything but ``v``; ``Jn`` is ``J`` at the
    start values (dense numpy), used to choose the pivots; ``const_mask[i, j]`` marks entries
    that depend on parameters only.  ``batched=False``: the updates with one CasADi call per
    scalar operation (the reference the batched updates are tested against).  Raises
    :class:`EliminationError` if no admissible pivot exists (the block is singular at the
    start values).
    """
    n = J.shape[0]
    rows_sym: list[dict[int, ca.SX]] = [dict() for _ in range(n)]
    rows_num: list[dict[int, float]] = [dict() for _ in range(n)]
    cols: list[set[int]] = [set() for _ in range(n)]
    Jc = ca.SX(J)
    r_idx, c_idx = Jc.sparsity().get_triplet()
    nz = Jc.nonzeros()
    for r, c, e in zip(r_idx, c_idx, nz):
        if e.is_zero():
            continue
        rows_sym[r][c] = e
        rows_num[r][c] = float(Jn[r, c])
        cols[c].add(r)
    nnz0 = sum(len(r) for r in rows_sym)
    rhs = [b[i] for i in range(n)]
    # entries that depend on parameters only (an updated entry no longer counts as one)
    constant = {(r, c) for r, c in zip(r_idx, c_idx)
                if const_mask is not None and const_mask[r, c]}
    active_rows = set(range(n))
    order: list[tuple[int, int]] = []
    fill = ops = 0
    min_ratio = np.inf
    fill_pivots = 0
    pivot_ratios: list = []
    def column_best(j):
        """The column's best admissible pivot (cost, row, ratio), the first of equal cost in
        the order of ``cols[j]``, or None."""
        cj = len(cols[j])
        colmax = max((abs(rows_num[i][j]) for i in cols[j]), default=0.0)
        if colmax == 0.0:
            return None
        out = None
        for i in cols[j]:
            a = abs(rows_num[i][j])
            if a < threshold * colmax or a == 0.0:
                continue
            cost = ((len(rows_sym[i]) - 1) * (cj - 1), (i, j) not in constant, -a / colmax)
            if out is None or cost < out[0]:
                out = (cost, i, a / colmax)
        return out

    # each column's best pivot, computed again only where the last elimination changed the
    # column (its rows, their values or their lengths): the Markowitz search over every
    # active column, first column first, without rescanning all of them at each step
    best_of: list = [column_best(j) for j in range(n)]
    for step in range(n):
        best = None
        for j in range(n):
            cb = best_of[j]
            if cb is not None and cols[j] is not None and (best is None or cb[0] < best[0]):
                best = (cb[0], cb[1], j, cb[2])
        if best is None:
            raise EliminationError(f"linear block of {n} unknowns is singular at the start "
                                   f"values after {step} eliminations")
        cost, i, j, ratio = best
        min_ratio = min(min_ratio, ratio)
        others = [k for k in cols[j] if k != i]
        if others and not all((k, j) in constant for k in cols[j]):
            col = ca.vertcat(*[ca.fabs(rows_sym[k][j]) for k in [i] + others])
            pivot_ratios.append((j, ca.fabs(rows_sym[i][j]) / ca.mmax(col), ratio))
        fill_before = fill
        order.append((i, j))
        active_rows.discard(i)
        piv_s, piv_n = rows_sym[i][j], rows_num[i][j]
        prow_s = {c: e for c, e in rows_sym[i].items() if c != j}
        prow_n = {c: rows_num[i][c] for c in prow_s}
        for c in prow_s:
            cols[c].discard(i)
        targets = [k for k in cols[j] if k != i]
        if batched and targets:
            # the same updates as below with one CasADi call per kind of operation: the
            # multipliers, their products with the pivot row (one outer product), the
            # updated entries, the fill and the right-hand sides (the same expressions)
            pcols = list(prow_s)
            m, p = len(targets), len(pcols)
            F = ca.vertcat(*[rows_sym[k].pop(j) for k in targets]) / piv_s
            upd, upd_at, fill_at = [], [], []
            for a, k in enumerate(targets):
                f_n = rows_num[k].pop(j) / piv_n
                ops += 1
                for b, c in enumerate(pcols):
                    constant.discard((k, c))
                    if c in rows_sym[k]:
                        upd.append((k, c))
                        upd_at.append(b * m + a)
                        rows_num[k][c] = rows_num[k][c] - f_n * prow_n[c]
                    else:
                        fill_at.append((k, c, b * m + a))
                        rows_num[k][c] = -f_n * prow_n[c]
                        cols[c].add(k)
                        fill += 1
                    ops += 1
            if p:
                E = ca.horzcat(*[prow_s[c] for c in pcols])
                if upd:
                    new = ca.vertcat(*[rows_sym[k][c] for k, c in upd]) - \
                        ca.vec(ca.densify(ca.mtimes(F, E)).nz[upd_at])
                    for (k, c), e in zip(upd, ca.vertsplit(new)):
                        rows_sym[k][c] = e
                if fill_at:
                    new = ca.vec(ca.densify(ca.mtimes(-F, E)).nz[[q for _, _, q in fill_at]])
                    for (k, c, _), e in zip(fill_at, ca.vertsplit(new)):
                        rows_sym[k][c] = e
            new = ca.vertcat(*[rhs[k] for k in targets]) - F * rhs[i]
            for k, e in zip(targets, ca.vertsplit(new)):
                rhs[k] = e
        for k in targets if not batched else ():
            f_s = rows_sym[k].pop(j) / piv_s
            f_n = rows_num[k].pop(j) / piv_n
            ops += 1
            for c, e in prow_s.items():
                constant.discard((k, c))
                if c in rows_sym[k]:
                    rows_sym[k][c] = rows_sym[k][c] - f_s * e
                    rows_num[k][c] = rows_num[k][c] - f_n * prow_n[c]
                else:
                    rows_sym[k][c] = -f_s * e
                    rows_num[k][c] = -f_n * prow_n[c]
                    cols[c].add(k)
                    fill += 1
                ops += 1
            rhs[k] = rhs[k] - f_s * rhs[i]
        fill_pivots += fill > fill_before
        cols[j] = None
        best_of[j] = None
        dirty = set(prow_s)
        for k in targets:
            dirty.update(rows_sym[k])
        for c in dirty:
            if cols[c] is not None:
                best_of[c] = column_best(c)
        rows_sym[i] = prow_s            # the pivot row keeps its remaining (later) columns
        rows_sym[i][j] = piv_s
    x: list[ca.SX | None] = [None] * n
    for i, j in reversed(order):
        acc = rhs[i]
        for c, e in rows_sym[i].items():
            if c != j:
                acc = acc - e * x[c]
                ops += 1
        x[j] = acc / rows_sym[i][j]
    stats = EliminationStats(n=n, nnz=nnz0, fill=fill, operations=ops,
                             min_pivot_ratio=float(min_ratio), fill_pivots=fill_pivots,
                             pivot_ratios=pivot_ratios)
    return ca.vertcat(*x), stats


def pivot_messages(name: str, degradations) -> list[str]:
    """One sentence per degraded pivot of :meth:`CompiledModel.pivot_degradations` (a list,
    or its JSON text as kept in a Dataset's attrs)."""
    if isinstance(degradations, str):
        degradations = json.loads(degradations)
    return [f"{name}: the pivot on {var} of the eliminated linear block (with {block}) "
            f"fell to {ratio:.2g} of its column at t = {t:.6g} s ({r0:.2g} at the start values "
            f"it was chosen at; warning below {PIVOT_WARN_RATIO:g}): the pivot order fixed at "
            f"compile time loses accuracy in this configuration; compile with "
            f"linear_blocks=\"solver\""
            for block, var, t, ratio, r0 in degradations]
