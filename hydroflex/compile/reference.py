"""The reference stages, the tests' oracle: :func:`compile_reference` runs the passes with
the stages that :func:`~hydroflex.compile.compile_model` batches done one equation and one
block at a time, with CasADi calls on each (slower, the same model)."""
from __future__ import annotations

import casadi as ca

from ..core import Component
from .base import AliasFree, Equation, FlatSystem, IndexReduced, Options, Solved, \
    check_linear_blocks
from .model import CompiledModel
from .pipeline import run_passes
from .rules import after_aliases, alias_parts, differentiate, differentiated, resolve


def compile_reference(system: Component, *, alias: bool = True, max_linear_block: int = 8,
                      linear_blocks: str = "eliminate") -> CompiledModel:
    """``system`` compiled by the reference implementation of the stages that
    :func:`compile_model` batches (alias elimination and BLT one equation and one block at a
    time, with CasADi calls on each): slower, the same model; not cached (for tests)."""
    options = Options(alias, max_linear_block, check_linear_blocks(linear_blocks),
                      reference=True)
    return run_passes(system, options, alias_pass=eliminate_aliases_reference,
                      differentiate_rows=_differentiate_one_by_one,
                      solve_blocks=_solve_blocks_one_by_one,
                      resolve_results=_resolve_one_by_one)


def eliminate_aliases_reference(flat: FlatSystem) -> AliasFree:
    """Alias elimination one equation at a time with CasADi calls on each (the reference
    :func:`hydroflex.compile.aliases.eliminate_aliases` is tested against)."""
    diffed = differentiated(flat)
    inputs = {fv.sym.name() for fv in flat.inputs}
    aliases: dict[str, ca.SX] = {}       # sym name -> expression
    unknown = {fv.sym.name() for fv in flat.vars}
    keep = []
    n_alias = 0
    users: dict[str, set[str]] = {}
    for eq in flat.eqs:
        r = eq.res
        if aliases:
            syms = [s for s in ca.symvar(r) if s.name() in aliases]
            if syms:
                r = ca.substitute(r, ca.vertcat(*syms),
                                  ca.vertcat(*[aliases[s.name()] for s in syms]))
        vs = [s for s in ca.symvar(r) if s.name() in unknown]
        target = _alias_target(flat, r, vs, diffed, inputs)
        if target is None:
            keep.append(Equation(r, eq.origin, eq.text, eq.level))
            continue
        v, expr = target
        # re-express earlier aliases that pointed at v (users: symbol -> the aliases
        # whose expression contains it, so this is not a scan over all aliases)
        expr_syms = [s.name() for s in ca.symvar(expr)]
        for k in users.pop(v.name(), ()):
            if k in aliases:
                aliases[k] = ca.substitute(aliases[k], v, expr)
                for n in expr_syms:
                    users.setdefault(n, set()).add(k)
        aliases[v.name()] = expr
        for n in expr_syms:
            users.setdefault(n, set()).add(v.name())
        unknown.discard(v.name())
        n_alias += 1
    # substitute all aliases into the kept equations in one pass
    if aliases:
        names = list(aliases)
        syms = ca.vertcat(*[flat.by_sym[n].sym for n in names])
        vals = ca.vertcat(*[aliases[n] for n in names])
        res = ca.substitute(ca.vertcat(*[e.res for e in keep]), syms, vals) if keep \
            else ca.SX()
        keep = after_aliases(flat, keep, [res[k] for k in range(len(keep))])
    flat.eqs = keep
    flat.log.append(f"aliases: {n_alias} variables eliminated by trivial equations")
    return AliasFree(flat, aliases, flat.log)


def _alias_target(flat, r, vs, diffed, inputs):
    """(var, expression) if r is a = +-b + c or a = c (c: parameters only), else None."""
    parts = alias_parts(flat, r, vs, diffed, inputs)
    if parts is None:
        return None
    v, o, cv_v, cv_o, rest = parts
    others = cv_o * o if o is not None else ca.SX(0)
    return v, -(others + rest) / cv_v


def _differentiate_one_by_one(ir: IndexReduced, rows: list[int]):
    for r in rows:
        differentiate(ir, r)


def _solve_blocks_one_by_one(sv: Solved, options: Options, blocks, rows, var_of, succ,
                             records, solve_block):
    """Each BLT block in order: its residuals resolved, its Jacobian, ``solve_block``."""
    for b, block in enumerate(blocks):
        brows = [rows[k] for k in block]
        bcols = [var_of[r] for r in brows]
        res = resolve(ca.vertcat(*[sv.E[r].res for r in brows]), sv.defs)
        v = ca.vertcat(*[sv.V[j].sym for j in bcols])
        J = ca.jacobian(res, v)
        records[b] = solve_block(brows, bcols, res, J, not ca.depends_on(J, v))


def _resolve_one_by_one(sv: Solved, results):
    """Each variable's alias expression and each output resolved on its own."""
    exprs = []
    for fv in results:
        e = sv.aliases.get(fv.sym.name(), fv.sym)
        exprs.append(resolve(e, sv.defs))
    out_exprs = []
    for name, e, unit, doc in sv.flat.outputs:
        e = ca.SX(e)
        syms = [s for s in ca.symvar(e) if s.name() in sv.aliases]
        if syms:
            e = ca.substitute(e, ca.vertcat(*syms),
                              ca.vertcat(*[sv.aliases[s.name()] for s in syms]))
        out_exprs.append(resolve(e, sv.defs))
    return exprs, out_exprs
