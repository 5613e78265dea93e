"""Pass 5, BLT and tearing: the block-lower-triangular order of the equations and what each
block becomes.

Scalar and small linear blocks are solved explicitly; a large linear block is eliminated or
left to the solver (:mod:`hydroflex.compile.linear`); nonlinear blocks are torn, their
residuals stay implicit.  The blocks are solved level by level (the reference stages: one by
one, :func:`hydroflex.compile.reference.solve_blocks_one_by_one`).
"""
from __future__ import annotations

import casadi as ca

from .. import graph
from .base import Options, Solved, StatesSelected, StructureError, extend
from .linear import solve_linear_block


def sort_and_solve(ss: StatesSelected, options: Options, solve_blocks=None) -> Solved:
    """The BLT blocks of ``ss`` solved: explicit solutions in ``defs``, the implicit unknowns
    and their residuals, the eliminated blocks' pivots.  ``solve_blocks(sv, options, blocks,
    rows, var_of, succ, records, solve_block)`` fills ``records`` (default: level by level)."""
    sv = extend(Solved, ss)
    unk = sv.unknowns
    var_of = {sv.eq_of[j]: j for j in unk}          # row -> col
    rows = sorted(var_of)
    sv.matched = [(r, var_of[r]) for r in rows]
    pos = {r: k for k, r in enumerate(rows)}
    succ = [[pos[sv.eq_of[j]] for j in sv.inc[r] if j in sv.eq_of and
             sv.eq_of[j] != r] for r in rows]
    blocks = graph.tarjan(len(rows), succ)
    defs = sv.defs
    V, E = sv.V, sv.E

    def solve_block(brows, bcols, res, J, linear):
        """One block, its residuals ``res`` resolved and ``J`` their Jacobian: what it adds
        to ``defs`` (here) and to the model (the returned record)."""
        rec = {"z": [], "explicit": 0, "linear": False, "eliminated": [],
               "pivots": ([], [], [], [])}
        v = ca.vertcat(*[V[j].sym for j in bcols])
        if linear and len(brows) <= options.max_linear_block:
            sol = solve_linear_block(sv, options, res, J, v, bcols, rec["eliminated"])
            for k, j in enumerate(bcols):
                defs[V[j].sym.name()] = sol[k]
            rec["explicit"] = len(brows)
            rec["linear"] = len(brows) > 1
            return rec
        n_piv = (len(sv.pivot_names), len(sv.pivot_exprs), len(sv.elimination_stats),
                 len(sv.block_choices))
        sol = solve_linear_block(sv, options, res, J, v, bcols, rec["eliminated"]) if \
            linear and options.linear_blocks != "solver" else None
        # the pivots of this block, taken out to be put back in the order of the blocks
        rec["pivots"] = (sv.pivot_names[n_piv[0]:], sv.pivot_exprs[n_piv[1]:],
                         sv.elimination_stats[n_piv[2]:], sv.block_choices[n_piv[3]:])
        del sv.pivot_names[n_piv[0]:], sv.pivot_exprs[n_piv[1]:]
        del sv.elimination_stats[n_piv[2]:], sv.block_choices[n_piv[3]:]
        if sol is not None:
            for k, j in enumerate(bcols):
                defs[V[j].sym.name()] = sol[k]
            rec["explicit"] = len(brows)
        elif linear:
            # a large linear block (a multibody chain's accelerations and constraint
            # forces): symbolic elimination would grow the expressions without bound, so
            # IDAS solves it (its Newton iteration converges in one step on it)
            rec["z"] = [(V[j], res[k], E[brows[k]]) for k, j in enumerate(bcols)]
        else:
            torn, residuals = _tear([res[k] for k in range(len(brows))],
                                    [V[j].sym for j in bcols])
            defs.update(torn)
            rec["explicit"] = len(torn)
            rec["z"] = [(V[j], residuals[k], E[brows[k]])
                        for k, j in enumerate(bcols) if k in residuals]
        return rec

    records: list[dict] = [None] * len(blocks)
    (solve_blocks or _blocks_by_level)(sv, options, blocks, rows, var_of, succ, records,
                                       solve_block)
    for block, rec in zip(blocks, records):
        sv.sizes.append(len(block))
        sv.n_explicit += rec["explicit"]
        sv.n_linear_blocks += rec["linear"]
        sv.eliminated += rec["eliminated"]
        for fv, r, eq in rec["z"]:
            sv.z.append(fv)
            sv.alg.append(r)
            sv.alg_eqs.append(eq)
        names, exprs, stats, choices = rec["pivots"]
        sv.block_choices += choices
        sv.pivot_names += names
        sv.pivot_exprs += exprs
        sv.elimination_stats += stats
    if n_torn := sum(len(b) for b in blocks) - sv.n_explicit - len(sv.z):
        raise StructureError(f"internal: {n_torn} variables lost in tearing")
    sv.resolved = _resolved_linear_blocks(sv, options)
    return sv


def _resolved_linear_blocks(sv: Solved, options: Options) -> str:
    """What ``linear_blocks`` came to: "eliminate" or "solver" (every block chosen alike
    by "auto"; the mode itself otherwise), "mixed", or "none" (no block was weighed)."""
    if options.linear_blocks != "auto":
        return options.linear_blocks
    chosen = {c["choice"] for c in sv.block_choices}
    return chosen.pop() if len(chosen) == 1 else ("mixed" if chosen else "none")


def _tear(res, syms):
    """Solve what can be solved explicitly inside an implicit block.

    Each residual k is matched to variable k; where it is linear in that variable with a
    coefficient free of the block's unknowns, the variable is expressed explicitly and
    substituted into the rest.  Returns ({sym name: expression in the remaining (tearing)
    variables}, {k: residual of the k-th equation that stays implicit}).
    """
    left = dict(enumerate(res))
    solved: dict[int, ca.SX] = {}
    progress = True
    while progress and len(left) > 1:
        progress = False
        unknown = ca.vertcat(*[syms[k] for k in left])
        for k, r in left.items():
            c = ca.jacobian(r, syms[k])
            if ca.depends_on(c, unknown) or c.is_zero():
                continue
            expr = -ca.substitute(r, syms[k], 0) / c
            del left[k]
            others = list(left)
            vals = ca.substitute([left[i] for i in others] + [solved[i] for i in solved],
                                 [syms[k]], [expr])
            for i, v in zip(others + list(solved), vals):
                (left if i in left else solved)[i] = v
            solved[k] = expr
            progress = True
            break
    return {syms[k].name(): e for k, e in solved.items()}, left


def _blocks_by_level(sv: Solved, options: Options, blocks, rows, var_of, succ, records,
                     solve_block):
    """The blocks in levels (a block's level is one more than the highest of the blocks
    it uses, so the blocks of one level are independent): each level's residuals are
    resolved by one ``substitute`` (of the solutions it uses), and its scalar linear blocks
    (most of them) are solved together (one Jacobian, one linearity test, one division);
    the other blocks of the level go through ``solve_block`` one by one.  Fills ``records``
    (by block)."""
    defs = sv.defs
    block_of = [0] * len(rows)
    for b, block in enumerate(blocks):
        for k in block:
            block_of[k] = b
    level = [0] * len(blocks)
    for b, block in enumerate(blocks):       # every block after the blocks it uses
        level[b] = 1 + max((level[block_of[s]] for k in block for s in succ[k]
                            if block_of[s] != b), default=-1)
    by_level: dict[int, list[int]] = {}
    for b in range(len(blocks)):
        by_level.setdefault(level[b], []).append(b)
    for lev in sorted(by_level):
        bs = by_level[lev]
        brows = {b: [rows[k] for k in blocks[b]] for b in bs}
        bcols = {b: [var_of[r] for r in brows[b]] for b in bs}
        allrows = [r for b in bs for r in brows[b]]
        res = ca.vertcat(*[sv.E[r].res for r in allrows])
        used = [s for s in ca.symvar(res) if s.name() in defs] if defs else []
        if used:
            res = ca.substitute(res, ca.vertcat(*used),
                                ca.vertcat(*[defs[s.name()] for s in used]))
        res = ca.vertsplit(res)
        start, at = {}, 0
        for b in bs:
            start[b], at = at, at + len(brows[b])
        scalar = [b for b in bs if len(brows[b]) == 1] if options.max_linear_block >= 1 else []
        if scalar:
            rs = ca.vertcat(*[res[start[b]] for b in scalar])
            vs = ca.vertcat(*[sv.V[bcols[b][0]].sym for b in scalar])
            J = ca.jacobian(rs, vs)
            jr, jc = J.sparsity().get_triplet()
            if len(jr) == len(scalar) and all(r == c for r, c in zip(jr, jc)):
                d = ca.diag(J)
                nonlinear = ca.which_depends(d, vs, 1, True)
                sol = ca.vertsplit(-ca.substitute(rs, vs, ca.DM.zeros(len(scalar))) / d)
                for k, b in enumerate(scalar):
                    if nonlinear[k]:
                        continue
                    defs[sv.V[bcols[b][0]].sym.name()] = sol[k]
                    records[b] = {"z": [], "explicit": 1, "linear": False,
                                  "eliminated": [], "pivots": ([], [], [], [])}
        for b in bs:
            if records[b] is None:
                r = ca.vertcat(*res[start[b]:start[b] + len(brows[b])])
                v = ca.vertcat(*[sv.V[j].sym for j in bcols[b]])
                J = ca.jacobian(r, v)
                records[b] = solve_block(brows[b], bcols[b], r, J, not ca.depends_on(J, v))
