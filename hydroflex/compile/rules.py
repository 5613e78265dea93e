"""The rules a pass and its reference variant (:mod:`hydroflex.compile.reference`) share:
which equation is an alias and which of its variables goes, what an equation becomes after
alias substitution, how index reduction adds a derivative and differentiates an equation, and
the substitution of explicit solutions into an expression."""
from __future__ import annotations

import casadi as ca

from ..core import derivative_name, time
from ..units import derivative_unit
from .base import Equation, FlatSystem, FlatVar, IndexReduced, StructureError


def differentiated(flat: FlatSystem) -> set[str]:
    """The symbol names of the variables whose derivative the components use."""
    known_der = {fv.path[4:-1] for fv in flat.vars if fv.level > 0}
    return {fv.sym.name() for fv in flat.vars if fv.level == 0 and fv.path in known_der}


def keep_score(flat: FlatSystem, s, diffed) -> tuple:
    """Sort key of a variable in an alias equation: the lowest is eliminated (plain port
    variables before component variables; never a differentiated one or a derivative)."""
    fv = flat.by_sym[s.name()]
    return (s.name() in diffed, fv.level > 0, fv.start_given, fv.path.count(".") <= 1 and
            "." not in fv.path.split(".")[-1], -len(fv.path))


def alias_parts(flat: FlatSystem, r, vs, diffed, inputs: set[str]):
    """(var, other var or None, their coefficients, the parameter part) of an alias
    equation ``cv_v var + cv_o other + rest = 0`` (``r`` in the unknowns ``vs``; ``rest`` of
    parameters only, ``inputs``: the input symbols' names), or None."""
    if len(vs) not in (1, 2) or not ca.is_linear(r, ca.vertcat(*vs)):
        return None
    coeffs = [ca.jacobian(r, v) for v in vs]
    if not all(c.is_constant() for c in coeffs):
        return None
    cv = [float(c) for c in coeffs]
    if any(c == 0 for c in cv):      # a variable that cancels out: not a plain alias
        return None
    if len(vs) == 2 and abs(abs(cv[0]) - abs(cv[1])) > 1e-14 * abs(cv[0]):
        return None
    rest = ca.substitute(r, ca.vertcat(*vs), ca.DM.zeros(len(vs)))
    if ca.depends_on(rest, time) or any(s.name() in inputs for s in ca.symvar(rest)):
        return None
    # choose which variable to eliminate: never a differentiated one or a derivative
    order = sorted(range(len(vs)), key=lambda k: keep_score(flat, vs[k], diffed))
    k = order[0]
    v = vs[k]
    if v.name() in diffed or flat.by_sym[v.name()].level > 0:
        return None
    o = vs[1 - k] if len(vs) == 2 else None
    return v, o, cv[k], cv[1 - k] if o is not None else 0.0, rest


def after_aliases(flat: FlatSystem, keep, res) -> list[Equation]:
    """The equations ``keep`` with their residuals ``res`` after alias substitution: those
    that became 0 == 0 dropped, one that became c == 0 (c != 0) refused by name."""
    out = []
    for r, e in zip(res, keep):
        r = ca.simplify(r) if r.is_constant() else r
        if r.is_constant():
            if abs(float(r)) > 0:
                raise StructureError(f"equation reduces to {float(r):g} == 0 after alias "
                                     f"elimination: {e.describe(flat.name_map())}")
            continue
        out.append(Equation(r, e.origin, e.text, e.level))
    return out


def incidence(ir: IndexReduced, res) -> set[int]:
    """The unknowns (indices in ``ir.V``) that ``res`` reads."""
    return {ir.vindex[s.name()] for s in ca.symvar(res) if s.name() in ir.vindex}


def new_derivative(ir: IndexReduced, j: int) -> int:
    """A new unknown der(V[j]) (index reduction); its index in V."""
    fv = ir.V[j]
    sym = ca.SX.sym(derivative_name(fv.path))
    d = FlatVar(derivative_name(fv.path), sym, derivative_unit(fv.unit),
                f"time derivative of {fv.path}", 0.0, False, level=fv.level + 1, base=fv.base)
    ir.V.append(d)
    ir.vindex[sym.name()] = len(ir.V) - 1
    ir.flat.by_sym[sym.name()] = d
    ir.A.append(-1)
    ir.A[j] = len(ir.V) - 1
    return ir.A[j]


def differentiate(ir: IndexReduced, i: int) -> int:
    """Append the time derivative of equation ``E[i]`` (its unknowns' derivatives added as
    needed); its index in E.  An input in it is refused by name."""
    eq = ir.E[i]
    js = sorted(ir.inc[i])
    for j in js:
        if ir.A[j] < 0:
            new_derivative(ir, j)
    by_sym = ir.flat.by_sym
    syms = [s for s in ca.symvar(eq.res) if s.name() in by_sym
            and by_sym[s.name()].kind == "input"]
    if syms:
        raise StructureError(f"index reduction would differentiate the input "
                             f"{by_sym[syms[0].name()].path} in "
                             f"{eq.describe(ir.flat.name_map())}; give its derivative as a "
                             "separate input or add a filter")
    v = ca.vertcat(*[ir.V[j].sym for j in js])
    dv = ca.vertcat(*[ir.V[ir.A[j]].sym for j in js])
    dres = ca.jtimes(eq.res, v, dv) + ca.jacobian(eq.res, time)
    ir.E.append(Equation(dres, eq.origin, eq.text, eq.level + 1))
    ir.inc.append(incidence(ir, dres))
    ir.B.append(-1)
    ir.B[i] = len(ir.E) - 1
    return ir.B[i]


def resolve(expr, defs: dict):
    """``expr`` with the explicit solutions ``defs`` {symbol name: expression} substituted."""
    syms = [s for s in ca.symvar(expr) if s.name() in defs]
    if not syms:
        return expr
    return ca.substitute(expr, ca.vertcat(*syms), ca.vertcat(*[defs[s.name()] for s in syms]))
