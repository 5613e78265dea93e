"""Pass 3, structure and index: the unknowns and their derivative links, a perfect matching
on variable families (an under-/over-determined or structurally singular model is reported
with the equations and variables involved, Dulmage-Mendelsohn), and Pantelides' algorithm
differentiating the constraint equations that need it."""
from __future__ import annotations

import sys

import casadi as ca

from .. import graph
from ..core import ModelError, time
from .base import AliasFree, Equation, FlatVar, IndexReduced, StructureError, extend
from .rules import differentiate, incidence, new_derivative


def reduce_index(af: AliasFree, differentiate_rows=None) -> IndexReduced:
    """The structure of ``af`` checked and its index reduced (Pantelides).
    ``differentiate_rows(ir, rows)`` appends the derivatives of the equations ``rows``
    (default: all in one ``jtimes``; the reference stages: one by one)."""
    ir = _setup_structure(af)
    _check_structure(ir)
    _pantelides(ir, differentiate_rows or _differentiate_rows)
    return ir


def _setup_structure(af: AliasFree) -> IndexReduced:
    flat = af.flat
    elim = set(af.aliases)
    V: list[FlatVar] = [fv for fv in flat.vars if fv.sym.name() not in elim]
    ir = extend(IndexReduced, af, V=V, vindex={fv.sym.name(): j for j, fv in enumerate(V)})
    # derivative links
    by_path = {fv.path: j for j, fv in enumerate(V)}
    A = ir.A = [-1] * len(V)
    for j, fv in enumerate(V):
        if fv.level > 0:
            base = by_path.get(fv.path[4:-1])
            if base is None:
                raise ModelError(f"internal: derivative {fv.path} without its variable")
            A[base] = j
    for j, fv in enumerate(V):
        fv.base = j if fv.level == 0 else -1
    for j, fv in enumerate(V):
        if A[j] >= 0:
            k, lvl = A[j], 1
            while k >= 0:
                V[k].base, V[k].level = j, lvl
                k, lvl = A[k], lvl + 1
    ir.E = list(flat.eqs)
    ir.inc = [incidence(ir, e.res) for e in ir.E]
    return ir


def _check_structure(ir: IndexReduced):
    """Counts and a perfect matching on variable families (a variable and its derivatives)."""
    fam = lambda j: ir.V[j].base
    families = sorted({fam(j) for j in range(len(ir.V))})
    finc = [{fam(j) for j in s} for s in ir.inc]
    n_e, n_v = len(ir.E), len(families)
    mc, mr = graph.max_matching(finc, n_e)
    if len(mr) == n_e == n_v:
        return
    over_r, over_c, under_r, under_c = graph.dulmage_mendelsohn(finc, n_e, families, mc, mr)
    names = ir.flat.name_map()
    msg = [f"model {ir.flat.name!r} is not well determined: {n_e} equations for {n_v} "
           "unknowns" + (" (a structurally singular subset)" if n_e == n_v else "")]
    if over_r:
        msg.append(f"over-determined: {len(over_r)} equations for {len(over_c)} variables "
                   f"[{ir.describe_vars(over_c)}]:")
        msg += ["    " + ir.E[i].describe(names) for i in sorted(over_r)[:12]]
    if under_c:
        msg.append(f"under-determined: no equation left for "
                   f"[{ir.describe_vars(c for c in under_c if c not in mc)}]; "
                   f"involved: [{ir.describe_vars(under_c)}] in equations:")
        msg += ["    " + ir.E[i].describe(names) for i in sorted(under_r)[:12]]
    raise StructureError("\n".join(msg))


def _differentiate_rows(ir: IndexReduced, rows: list[int]):
    """:func:`~hydroflex.compile.rules.differentiate` each of ``rows`` in turn (the same
    derivatives and equations, in the same order), with one ``jtimes`` and one time
    Jacobian for all."""
    if len(set(rows)) != len(rows) or len(rows) < 2:
        for r in rows:
            differentiate(ir, r)
        return
    js_of = []
    for i in rows:
        js = sorted(ir.inc[i])
        for j in js:
            if ir.A[j] < 0:
                new_derivative(ir, j)
        js_of.append(js)
    res = ca.vertcat(*[ir.E[i].res for i in rows])
    if ir.flat.inputs:
        input_vector = ca.vertcat(*[fv.sym for fv in ir.flat.inputs])
        hit = set(ca.jacobian_sparsity(res, input_vector).get_triplet()[0])
        if hit:
            differentiate(ir, rows[min(hit)])        # raises, naming the input
            raise StructureError("internal: an input in a differentiated equation")
    js = sorted({j for s in js_of for j in s})
    v = ca.vertcat(*[ir.V[j].sym for j in js])
    dv = ca.vertcat(*[ir.V[ir.A[j]].sym for j in js])
    dres = ca.vertsplit(ca.jtimes(res, v, dv) + ca.jacobian(res, time))
    for i, d in zip(rows, dres):
        eq = ir.E[i]
        ir.E.append(Equation(d, eq.origin, eq.text, eq.level + 1))
        ir.inc.append(incidence(ir, d))
        ir.B.append(-1)
        ir.B[i] = len(ir.E) - 1


def _pantelides(ir: IndexReduced, differentiate_rows):
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(ir.E) + 1000))
    ir.B = [-1] * len(ir.E)
    match_col, match_row = {}, {}
    n0 = len(ir.E)
    n_diff = 0
    for k in range(n0):
        i = k
        for _ in range(50):
            seen_cols = set()
            allowed = lambda c: ir.A[c] < 0
            colored_rows = []
            ok = _augment_colored(ir, i, allowed, match_col, match_row, seen_cols,
                                  colored_rows)
            if ok:
                break
            for j in sorted(seen_cols):
                new_derivative(ir, j)
            differentiate_rows(ir, colored_rows)
            n_diff += len(colored_rows)
            for j in sorted(seen_cols):
                match_col[ir.A[j]] = ir.B[match_col[j]]
                match_row[ir.B[match_col[j]]] = ir.A[j]
            i = ir.B[i]
        else:
            raise StructureError(f"index reduction did not terminate at "
                                 f"{ir.E[k].describe(ir.flat.name_map())}")
    ir.log.append(f"index reduction (Pantelides): {n_diff} equation(s) differentiated"
                  + "".join(f"\n    differentiated {ir.E[i].describe(ir.flat.name_map())}"
                            for i in range(n0, len(ir.E))))


def _augment_colored(ir, row, allowed, match_col, match_row, seen_cols, colored_rows):
    """Augmenting path search that records the coloured rows and columns (Pantelides)."""
    colored_rows.append(row)
    for c in sorted(ir.inc[row]):
        if allowed(c) and c not in match_col:
            match_col[c], match_row[row] = row, c
            return True
    for c in sorted(ir.inc[row]):
        if allowed(c) and c not in seen_cols:
            seen_cols.add(c)
            if _augment_colored(ir, match_col[c], allowed, match_col, match_row,
                                seen_cols, colored_rows):
                match_col[c], match_row[row] = row, c
                return True
    return False
