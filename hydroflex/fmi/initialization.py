"""The initialisation an exported FMU solves in initialization mode, from a compiled model.

A model asks for its start in ``System.default_experiment["init"]``
(:func:`hydroflex.initialize.model_initialization`): ``"steady"`` (static equilibrium: every state
derivative zero, except the states in ``free``; the variables in ``fix`` held) or ``"start"`` (the
start values the user gave held, the algebraic equations solved). The native solver finds that
point with :func:`hydroflex.initialize.initial_point` for the parameters of each run; an FMU must
do the same for the parameters an importer sets before or in initialization mode, as Modelica
tools' FMUs do, or its start is the export's equilibrium for the old parameters.

So the export carries the same equations as an :class:`~hydroflex.fmi.spec.Initialization`: a
residual of ``(t, x, z, u, p, x_entry)`` in the unknowns ``[x; z]`` that ``hf_core.c`` drives to
zero in ``fmi2ExitInitializationMode`` / ``fmi3ExitInitializationMode`` by a damped Gauss-Newton
(Levenberg-Marquardt) iteration, in the variables scaled by their nominals and the rows by their
Jacobian row norms, from the values the instance has then (the export's equilibrium, or the
guesses the importer set). Its steps lie in the row space of the Jacobian, so a direction the
equations leave free (a closed chamber's oil volume) keeps the value it had, as
``initial_point`` keeps "the solution nearest to the start values". The rows are those of
``hydroflex.initialize`` (scaled the same way):

* steady: ``alg``; ``(v - fix) / scale`` for every held variable; ``ode_k / scale_k`` for every
  state that is neither free nor cyclic (:func:`hydroflex.initialize.cyclic_states`: a shaft
  angle in steady motion); ``(x_k - x_entry_k) / scale_k`` for a cyclic state not held;
* start: ``alg``; ``(v - start) / scale`` for every variable with a given start value that is not
  a state itself (a state's own given start is its FMU start value: ``x_k - x_entry_k``, so an
  importer's start value is honoured); every state that these rows leave undetermined held at its
  value on entry. A start whose every given value is a state's own needs no solve (the states
  start at their exact start values, the algebraic variables follow), and none is exported.

The states the solve computes are exported with ``initial="approx"`` (their start value is the
guess), the others ``initial="exact"``.
"""
from __future__ import annotations

import fnmatch

import casadi as ca

from .. import graph
from ..core import ModelError
from ..initialize import cyclic_states, model_initialization
from .spec import Initialization


def _bare_state(expr, x) -> int | None:
    """The index of the state that ``expr`` is (exactly the symbol), else None."""
    if expr.is_symbolic():
        for k in range(x.numel()):
            if ca.is_equal(expr, x[k]):
                return k
    return None


def initialization_of(model, substitute=lambda e: e) -> Initialization | None:
    """The :class:`Initialization` of a CompiledModel's own start (None if its start needs no
    solve); ``substitute`` maps an expression onto the exported parameters (hidden parameters
    replaced by their values)."""
    own = model_initialization(model)
    mode, fix, patterns = own["mode"], own["fix"], list(own["free"])
    index = {fv.path: k for k, fv in enumerate(model.variables)}
    for path in fix:
        if path not in index:
            raise ModelError(f"model {model.name!r}: default_experiment init fixes {path!r}, which is not a variable")
    x, nx, nz = model.x, model.x.numel(), model.z.numel()
    x_entry = ca.SX.sym("x_entry", nx)
    rows, labels = [], []
    if nz:
        rows.append(model.alg)
        labels += [eq.describe() for eq in model.residual_eqs]
    held = dict(fix)
    if mode == "start":
        held = {fv.path: fv.start for fv in model.variables if fv.start_given}
        held.update(fix)
    held_rows, own_state, bare_rows = [], set(), set()
    for path in sorted(held):
        fv = model.variables[index[path]]
        e = model.var_exprs[index[path]]
        k = _bare_state(e, x) if mode == "start" else None
        if k is not None:
            own_state.add(k)
            bare_rows.add(len(held_rows))
            held_rows.append(((x[k] - x_entry[k]) / fv.scale, f"start value {path} (the FMU's start value)"))
        else:
            held_rows.append(((e - held[path]) / fv.scale, f"start value {path} = {held[path]:g}"))
    if mode == "start" and len(own_state) == len(held_rows):
        return None                     # nothing but the states' own start values: no solve
    rows += [r for r, _ in held_rows]
    labels += [lab for _, lab in held_rows]
    computed = [True] * nx
    if mode == "steady":
        free = {k for k, fv in enumerate(model.states) if any(fnmatch.fnmatchcase(fv.path, p) for p in patterns)}
        if patterns and not free:
            raise ModelError(f"model {model.name!r}: no state matches free={patterns}")
        # a cyclic state (a shaft angle, in no equation but its own derivative's) is left out
        # of the steady conditions and held at its value on entry, as hydroflex.initialize does
        # (its derivative is a constant speed, not zero)
        cyclic = {k for k, fv in enumerate(model.states) if fv.path in cyclic_states(model)} - free
        keep = [k for k in range(nx) if k not in free and k not in cyclic]
        rows += [model.ode[k] / model.states[k].scale for k in keep]
        labels += [f"der({model.states[k].path}) = 0" for k in keep]
        for k in sorted(cyclic):
            if model.states[k].path not in held:
                rows.append((x[k] - x_entry[k]) / model.states[k].scale)
                labels.append(f"cyclic state {model.states[k].path} held at its start value")
                computed[k] = False
    else:
        # as hydroflex.initialize: a held row determines a state it depends on directly or through
        # z (any state in the algebraic equations); the states left over stay at their entry value
        w = ca.vertcat(model.x, model.z)
        alg_x = set(ca.jacobian(model.alg, model.x).sparsity().get_triplet()[1]) if nz and nx else set()
        hr = ca.vertcat(*[r for r, _ in held_rows])
        inc = [set() for _ in range(hr.numel())]
        for r, c in zip(*ca.jacobian(hr, w).sparsity().get_triplet()):
            inc[r] |= {c} if c < nx else alg_x
        matched, _ = graph.max_matching(inc, len(inc))
        for k, fv in enumerate(model.states):
            if k not in matched:
                rows.append((x[k] - x_entry[k]) / fv.scale)
                labels.append(f"state {fv.path} held at its start value")
        computed = [k in matched and matched[k] not in bare_rows for k in range(nx)]
    residual = substitute(ca.vertcat(*rows)) if rows else ca.SX(0, 1)
    return Initialization(mode=mode, residual=residual, x_entry=x_entry, labels=labels, computed=computed)
