"""Pass 1, flatten: every variable, parameter and equation of a hierarchy by dotted path.

Connection sets (union-find over the ports) give across-equalities and through-sums; an
unconnected port's through variables are 0; unconnected signal inputs become model inputs.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..core import Component, ModelError, PortInstance, VarInstance, derivative_name
from ..units import derivative_unit
from .base import Equation, FlatSystem, FlatVar
from .symbolic import component_equations


def _equation_sides(value, origin: str) -> list[tuple[ca.SX, ca.SX]]:
    """``lhs == rhs`` (scalar or vector SX) -> list of its scalar sides ``(lhs, rhs)``."""
    if isinstance(value, (list, tuple)):
        return [r for v in value for r in _equation_sides(v, origin)]
    if isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{origin}: an equation evaluated to the constant {value}; write "
                         "equations with symbols as `lhs == rhs`")
    if not isinstance(value, ca.SX):
        value = ca.SX(value)
    out = []
    for e in ([value] if value.numel() == 1 else ca.vertsplit(ca.vec(value))):
        if not e.is_op(ca.OP_EQ):
            raise ModelError(f"{origin}: equation {str(e)[:80]!r} is not of the form lhs == rhs")
        out.append((e.dep(0), e.dep(1)))
    return out


def _register(flat: FlatSystem, vi: VarInstance, kind=None):
    fv = FlatVar(vi.path, vi.sym, vi.unit, vi.doc, float(vi.start), vi.start_given,
                 vi.min, vi.max, vi.decl.nominal, kind or vi.kind, vi.decl.state_priority,
                 guess_given=getattr(vi, "guess_given", False),
                 min_param=vi.min_param, max_param=vi.max_param,
                 unguessed=float(vi.decl.start) if getattr(vi, "guess_given", False) and
                 not vi.start_given else None)
    {"parameter": flat.params, "input": flat.inputs}.get(fv.kind, flat.vars).append(fv)
    flat.by_sym[vi.sym.name()] = fv
    if vi.der_sym is not None:
        _register_der(flat, fv, vi.der_sym)
    return fv


def _register_der(flat: FlatSystem, fv: FlatVar, sym):
    d = FlatVar(derivative_name(fv.path), sym, derivative_unit(fv.unit),
                f"time derivative of {fv.path}", 0.0, False, kind="variable",
                level=fv.level + 1)
    flat.vars.append(d)
    flat.by_sym[sym.name()] = d


def flatten(system: Component) -> FlatSystem:
    """The flat model of ``system``: its components' equations, the connection equations,
    every declaration registered by dotted path, the outputs."""
    flat = FlatSystem(system.name)
    comps = list(system.walk())
    ports: list[PortInstance] = []
    sides: list[tuple[ca.SX, ca.SX]] = []
    for comp in comps:
        where = f"{comp.path or system.name} ({type(comp).__name__})"
        for eq in component_equations(comp, where):
            for lhs, rhs in _equation_sides(eq, where):
                sides.append((lhs, rhs))
                flat.eqs.append(Equation(None, where, str(eq)))
        for port in comp._ports.values():
            if port.owner is comp:
                ports.append(port)
    if sides:        # the residuals lhs - rhs, all in one subtraction
        res = ca.vertsplit(ca.vertcat(*[s[0] for s in sides])
                           - ca.vertcat(*[s[1] for s in sides]))
        for eq, r in zip(flat.eqs, res):
            eq.res = r
    # declarations are registered after equations() ran, so every der() symbol exists
    for comp in comps:
        for vi in comp._decls.values():
            _register(flat, vi)
    # connection sets (union-find over ports)
    parent = {id(p): id(p) for p in ports}

    def root(k):
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for comp in comps:
        for conn in comp._connections:
            for p in conn:
                if id(p) not in parent:
                    raise ModelError(f"{comp.path or system.name}: port {p.path} belongs to a "
                                     "component that is not part of this system")
            for p in conn[1:]:
                parent[root(id(p))] = root(id(conn[0]))
    sets: dict[int, list[PortInstance]] = {}
    for p in ports:
        sets.setdefault(root(id(p)), []).append(p)
    for group in sets.values():
        _connection_equations(flat, group)
    for comp in comps:
        prefix = f"{comp.path}." if comp.path else ""
        for name, (expr, unit, doc) in comp._outputs.items():
            flat.outputs.append((prefix + name, expr, unit, doc))
    flat.log.append(f"flatten: {len(flat.vars)} variables (with derivatives), "
                    f"{len(flat.params)} parameters, {len(flat.inputs)} inputs, "
                    f"{len(flat.eqs)} equations")
    return flat


def _connection_equations(flat: FlatSystem, group):
    ctype = group[0].type
    is_signal = ctype.causality is not None
    if is_signal:
        sources = [p for p in group if p.type.causality == "output"]
        if len(sources) > 1:
            raise ModelError("signal outputs connected together: "
                             + ", ".join(p.path for p in sources))
        if not sources:       # only inputs: one model input shared by all of them
            first = group[0]
            for name, vi in first.vars.items():
                _register(flat, vi, kind="input")
                for other in group[1:]:
                    _register(flat, other.vars[name])
                    flat.eqs.append(Equation(other.vars[name].sym - vi.sym,
                                             f"connection {other.path} = {first.path}",
                                             f"{other.path}.{name} == {first.path}.{name}"))
            return
    for p in group:
        for vi in p.vars.values():
            _register(flat, vi)
    names = "(" + ", ".join(p.path for p in group) + ")"
    for name, decl in ctype.declarations().items():
        through = type(decl).__name__ == "Through"
        syms = [p.vars[name].sym for p in group]
        if through:
            what = "unconnected port" if len(group) == 1 else "connection"
            flat.eqs.append(Equation(ca.sum1(ca.vertcat(*syms)), f"{what} {names}",
                                     f"sum of {name} over {names} == 0"))
        else:
            for p, s in zip(group[1:], syms[1:]):
                flat.eqs.append(Equation(s - syms[0], f"connection {names}",
                                         f"{p.path}.{name} == {group[0].path}.{name}"))
