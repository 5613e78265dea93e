"""Pass 2, aliases: ``a = b``, ``a = -b`` and ``a = f(parameters)`` substituted away.

Batched: one Jacobian of all equations decides most aliases on numbers; the reference path,
one equation at a time, is :func:`hydroflex.compile.reference.eliminate_aliases_reference`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..core import time
from .base import AliasFree, Equation, FlatSystem
from .rules import after_aliases, alias_parts, differentiated, keep_score


def eliminate_aliases(flat: FlatSystem) -> AliasFree:
    """Alias elimination, equation by equation in flattening order, as
    :func:`~hydroflex.compile.reference.eliminate_aliases_reference`
    does it, but decided on numbers: one Jacobian of
    all equations gives each equation's unknowns and (constant) coefficients, the aliases
    are kept as ``a = alpha * root + offset`` (alpha a number, the offset a combination of
    the equations' parameter parts), and the expressions are built once at the end.  An
    equation where substituting the aliases could cancel terms (two of its unknowns are
    aliases of one variable, or one is an alias of parameters alone), or where the choice
    of variable depends on the order CasADi lists the symbols (a tie), takes the reference
    path on its substituted residual."""
    eqs = flat.eqs
    if not eqs:
        flat.log.append("aliases: 0 variables eliminated by trivial equations")
        return AliasFree(flat, {}, flat.log)
    diffed = differentiated(flat)
    inputs = {fv.sym.name() for fv in flat.inputs}
    aliases: dict[str, ca.SX] = {}       # sym name -> expression
    V = flat.vars
    nv, n_eq = len(V), len(eqs)
    X = ca.vertcat(*[fv.sym for fv in V])
    R = ca.vertcat(*[e.res for e in eqs])
    TU = ca.vertcat(time, *[fv.sym for fv in flat.inputs])
    P = ca.vertcat(*[fv.sym for fv in flat.params]) if flat.params else ca.SX(0, 1)
    # each equation's unknowns; the coefficients (constant or not, and their values) of
    # the equations with at most two (only those can be aliases without a cancellation)
    sr, sc = ca.jacobian_sparsity(R, X).get_triplet()
    rows: list[list[tuple[int, float | None]]] = [[] for _ in range(n_eq)]
    for r, c in zip(sr, sc):
        rows[r].append((c, None))
    few = [k for k in range(n_eq) if len(rows[k]) <= 2]
    if few:
        J = ca.jacobian(R[few], X)
        jr, jc = J.sparsity().get_triplet()
        Jnz = J.nz[:]
        everything = ca.vertcat(X, P, TU)
        nonconst = set(ca.jacobian_sparsity(Jnz, everything).get_triplet()[0])
        jval = np.asarray(ca.Function("jval", [everything], [Jnz])(
            np.zeros(everything.numel())), float).ravel()
        coef = {(few[r], c): None if m in nonconst else float(jval[m])
                for m, (r, c) in enumerate(zip(jr, jc))}
        for k in few:
            rows[k] = [(c, coef.get((k, c))) for c, _ in rows[k]]
    tdep = set(ca.jacobian_sparsity(R, TU).get_triplet()[0])
    R0 = ca.substitute(R, X, ca.DM.zeros(nv))
    basis = [R0]                     # offsets are combinations of these SX entries
    n_basis = n_eq
    alpha: dict[int, float] = {}     # aliased variable -> alpha, root (-1: none), offset
    root: dict[int, int] = {}
    offset: dict[int, dict[int, float]] = {}
    users: dict[int, set[int]] = {}
    keep: list[Equation] = []
    unknown = {fv.sym.name() for fv in V}
    vidx = {fv.sym.name(): i for i, fv in enumerate(V)}
    score = [keep_score(flat, fv.sym, diffed) for fv in V]

    def add(acc, coef, off):
        for b, w in off.items():
            acc[b] = acc.get(b, 0.0) + coef * w

    def make_alias(v, o, cv_v, cv_o, rest):
        """v = -(cv_o * o + rest) / cv_v, rest a combination of the basis."""
        a = -cv_o / cv_v if o >= 0 else 0.0
        off = {b: -w / cv_v for b, w in rest.items()}
        for u in users.pop(v, ()):
            add(offset[u], alpha[u], off)
            alpha[u] *= a
            root[u] = o
            if o >= 0:
                users.setdefault(o, set()).add(u)
        alpha[v], root[v], offset[v] = a, o, off
        if o >= 0:
            users.setdefault(o, set()).add(v)
        unknown.discard(V[v].sym.name())

    def expressions(idx):
        """The current alias expressions of the variables ``idx`` (SX column)."""
        ri, ci, av, mi, mj, mv, xi, xj, xv = [], [], [], [], [], [], [], [], []
        for k, u in enumerate(idx):
            if root[u] >= 0:
                ri.append(k), ci.append(root[u]), av.append(alpha[u])
            for b, w in offset[u].items():
                if b < n_eq:
                    mi.append(k), mj.append(b), mv.append(w)
                else:
                    xi.append(k), xj.append(b - n_eq), xv.append(w)
        A = ca.DM.triplet(ri, ci, ca.DM(av), len(idx), nv)
        M = ca.DM.triplet(mi, mj, ca.DM(mv), len(idx), n_eq)
        out = ca.mtimes(A, X) + ca.mtimes(M, R0)
        if xi:      # the parameter parts of aliases found on the reference path
            if len(basis) > 1:           # (a few: one vertcat of them, when new)
                basis[1:] = [ca.vertcat(*basis[1:])]
            out += ca.mtimes(ca.DM.triplet(xi, xj, ca.DM(xv), len(idx), n_basis - n_eq),
                             basis[1])
        return out

    n_alias = 0
    for k, eq in enumerate(eqs):
        fast = True
        roots: dict[int, float | None] = {}
        for u, c in rows[k]:
            if u in alpha:
                w = root[u]
                c = None if c is None else alpha[u] * c
            else:
                w = u
            if w < 0 or w in roots:         # a cancellation is possible
                fast = False
                break
            roots[w] = c
        if fast:
            vs = list(roots)
            cv = list(roots.values())
            if len(vs) not in (1, 2) or any(c is None or c == 0 for c in cv) or \
                    (len(vs) == 2 and abs(abs(cv[0]) - abs(cv[1])) > 1e-14 * abs(cv[0])) \
                    or k in tdep:
                keep.append(eq)
                continue
            if len(vs) == 2 and score[vs[0]] == score[vs[1]]:
                # a tie: the first in CasADi's order of symbols is eliminated
                if any(u in alpha for u, _ in rows[k]):
                    fast = False            # (its order after the substitution)
                else:
                    first = next(vidx[s.name()] for s in ca.symvar(eq.res)
                                 if s.name() in vidx)
                    j = vs.index(first)
            else:
                j = min(range(len(vs)), key=lambda i: score[vs[i]])
            if fast:
                v = vs[j]
                if V[v].sym.name() in diffed or V[v].level > 0:
                    keep.append(eq)
                    continue
                rest = {k: 1.0}
                for u, c in rows[k]:
                    if u in alpha:
                        add(rest, c, offset[u])
                o = vs[1 - j] if len(vs) == 2 else -1
                make_alias(v, o, cv[j], cv[1 - j] if o >= 0 else 0.0, rest)
                n_alias += 1
                continue
        # the reference path on the substituted residual
        r = eq.res
        sub = [u for u, _ in rows[k] if u in alpha]
        if sub:
            r = ca.substitute(r, ca.vertcat(*[V[u].sym for u in sub]), expressions(sub))
        vs = [s for s in ca.symvar(r) if s.name() in unknown]
        parts = alias_parts(flat, r, vs, diffed, inputs)
        if parts is None:
            keep.append(Equation(r, eq.origin, eq.text, eq.level))
            continue
        v, o, cv_v, cv_o, rest = parts
        basis.append(rest)
        make_alias(vidx[v.name()], -1 if o is None else vidx[o.name()], cv_v, cv_o,
                   {n_basis: 1.0})
        n_basis += 1
        n_alias += 1
    # substitute all aliases into the kept equations in one pass
    idx = list(alpha)
    if idx:
        vals = expressions(idx)
        aliases = dict(zip([V[u].sym.name() for u in idx], ca.vertsplit(vals)))
        if keep:
            res = ca.vertsplit(ca.substitute(ca.vertcat(*[e.res for e in keep]),
                                             ca.vertcat(*[V[u].sym for u in idx]), vals))
            keep = after_aliases(flat, keep, res)
    flat.eqs = keep
    flat.log.append(f"aliases: {n_alias} variables eliminated by trivial equations")
    return AliasFree(flat, aliases, flat.log)

