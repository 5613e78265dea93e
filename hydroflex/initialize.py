"""Consistent initialisation of a compiled model (solved once, by a damped Gauss-Newton).

Two modes:

``"start"``   the variables whose start value the user gave are held; every state that these
              do not determine keeps its declared start; the algebraic equations are solved.
``"steady"``  static equilibrium: all state derivatives are zero (velocities zero, pressures
              that hold the load, springs preloaded); only the variables in ``fix`` are held.
              Where the equilibrium leaves a direction free (a closed chamber, say), the
              solution nearest to the start values is taken.  A *cyclic* state (one that
              appears in no equation but its own derivative's: a shaft angle) is left out of
              the steady conditions and kept at its start value, so "steady" for a machine
              in steady motion means constant speed (:func:`cyclic_states`; ``cyclic=False``
              turns this off, ``cyclic=[paths]`` names them).

Guesses (``guess=`` on a component, ``start=`` in "steady") are one more starting point, not
the only one: when the start from them fails, it is tried again with one component's guesses
replaced by its declared start values at a time (the last added first, at most three), then
with none of them; the first start found is taken (``info["guesses_dropped"]`` names the dropped).

The unknowns are scaled by their nominal values and every equation by its Jacobian row norm,
so a residual below ``tol`` means "consistent to ``tol`` of each variable's scale".
"""
from __future__ import annotations

import fnmatch
import re
import warnings

import casadi as ca
import numpy as np

from . import graph
from .core import ModelError


class InitializationError(ModelError):
    """No consistent initial point was found (names the equations that stay violated)."""


class InitializationWarning(UserWarning):
    """The initial point was found but looks unphysical: a variable at its lower bound (a
    chamber at 0 Pa, which holds no load and, drained, refills only slowly) or far from the
    guess the user gave where the guesses chose the point (:func:`suspicious_start`)."""


HINT = ("To steer it: give guesses near the values you expect (guess={...} on a component, "
        "or start={path: value} in simulate, which init='steady' takes as guesses); hold a "
        "value with fix={path: value} (init='steady') or start= (init='start'); or let a "
        "state drift with free=[path or pattern] (its derivative is then not forced to zero, "
        "e.g. a closed chamber whose pressure the load decides).")


def _names(model):
    """{CasADi symbol name: dotted path} for every symbol of the compiled model."""
    return {fv.sym.name(): fv.path for fv in (*model.variables, *model.params, *model.inputs,
                                              *model.states, *model.algebraics)}


def describe_equation(model, eq, res, names=None) -> str:
    """An implicit equation in user words: where it comes from, its text with variable paths
    when short, else the variables it involves (from its residual ``res``)."""
    names = names if names is not None else _names(model)
    text = eq.describe(names)
    if "@" not in text and len(text) <= 160:
        return text
    involved = sorted({names.get(s.name(), s.name()) for s in ca.symvar(res)}
                      & set(names.values()))
    return f"{eq.origin}: an equation in {', '.join(involved[:8])}" + \
        (f" and {len(involved) - 8} more" if len(involved) > 8 else "")


def _var_index(model):
    """{variable path: its row in model.variables} (kept on the model; read only)."""
    index = model.cache.get("variable_index")
    if index is None or len(index) != len(model.variables):
        index = model.cache["variable_index"] = {fv.path: k for k, fv in
                                                 enumerate(model.variables)}
    return index


def _free_states(model, patterns):
    """The sorted paths of the states matching any of the glob ``patterns`` (kept per
    pattern list on the model)."""
    memo = model.cache.setdefault("free_states", {})
    key = tuple(patterns)
    if key not in memo:
        memo[key] = tuple(sorted(fv.path for fv in model.states
                                 if any(fnmatch.fnmatchcase(fv.path, pat) for pat in patterns)))
    return memo[key]


def cyclic_states(model) -> tuple:
    """The paths of the states that appear in no equation but their own derivative's (in
    no right-hand side of the ODEs, no algebraic equation): a shaft's angle turning at a
    steady speed.  Their value never matters to the rest, so a steady start leaves their
    derivative free and keeps their start value (kept on the model)."""
    if "cyclic_states" not in model.cache:
        nx = model.x.numel()
        used = set()
        if nx:
            rhs = ca.vertcat(model.ode, model.alg) if model.z.numel() else model.ode
            used = set(ca.jacobian(rhs, model.x).sparsity().get_triplet()[1])
        model.cache["cyclic_states"] = tuple(fv.path for k, fv in enumerate(model.states)
                                             if k not in used)
    return model.cache["cyclic_states"]


def _problem(model, mode, held_paths, free=(), cyclic=()):
    """Cached residual and Jacobian of the initial equations in the scaled unknowns w.

    Function (w, p, u, t, held values, state guesses) -> residuals; plus their labels.
    """
    key = ("init", mode, held_paths, free, cyclic)
    if key in model.cache:
        return model.cache[key]
    index = _var_index(model)
    nx, nz = model.x.numel(), model.z.numel()
    sx = np.array([fv.scale for fv in model.states])
    sz = np.array([fv.scale for fv in model.algebraics])
    w = ca.SX.sym("w", nx + nz)
    held = ca.SX.sym("held", len(held_paths))
    guess = ca.SX.sym("guess", nx)
    x = w[:nx] * sx if nx else ca.SX(0, 1)
    z = w[nx:] * sz if nz else ca.SX(0, 1)
    subst = lambda e: ca.substitute(e, ca.vertcat(model.x, model.z), ca.vertcat(x, z))
    values = subst(model.var_exprs)
    rows, labels = [], []
    if nz:
        rows.append(subst(model.alg))
        names = _names(model)
        labels += [describe_equation(model, eq, model.alg[k], names)
                   for k, eq in enumerate(model.residual_eqs)]
    for k, path in enumerate(held_paths):
        rows.append((values[index[path]] - held[k]) / model.variables[index[path]].scale)
        labels.append(f"start value {path}")
    if mode == "steady":
        keep = [k for k, fv in enumerate(model.states)
                if fv.path not in free and fv.path not in cyclic]
        if keep:
            rows.append(ca.vertcat(*[subst(model.ode[k]) / sx[k] for k in keep]))
        labels += [f"der({model.states[k].path}) = 0" for k in keep]
        for k, fv in enumerate(model.states):
            if fv.path in cyclic and fv.path not in held_paths:
                rows.append((x[k] - guess[k]) / sx[k])
                labels.append(f"cyclic state {fv.path} held at its start")
    else:
        # hold every state that the given start values leave undetermined at its guess.
        # The algebraic equations determine z from x (index 1), so a held value determines a
        # state it depends on directly, or through z (any state the algebraic equations hold)
        held_rows = ca.vertcat(*rows[1:] if nz else rows) if len(rows) > (1 if nz else 0) \
            else ca.SX(0, 1)
        alg_x = set()
        if nz:
            sp = ca.jacobian(rows[0], w[:nx]).sparsity() if nx else None
            alg_x = set(sp.get_triplet()[1]) if sp is not None else set()
        inc = [set() for _ in range(held_rows.numel())]
        if held_rows.numel():
            sp = ca.jacobian(held_rows, w).sparsity()
            for r, c in zip(*sp.get_triplet()):
                inc[r] |= {c} if c < nx else alg_x
        mc, _ = graph.max_matching(inc, len(inc))
        for k, fv in enumerate(model.states):
            if k not in mc:
                rows.append((x[k] - guess[k]) / sx[k])
                labels.append(f"state {fv.path} held at its start")
    g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    args = [w, model.p, model.u, model.t, held, guess]
    fun = ca.Function("init_res", args, [g])
    jac = ca.Function("init_jac", args, [ca.densify(ca.jacobian(g, w))])
    model.cache[key] = (fun, jac, labels, sx, sz)
    return model.cache[key]


def model_initialization(model):
    """The model's own initialisation, ``System.default_experiment["init"]``: a mode
    (``"start"`` or ``"steady"``) or a dict ``{"mode": ..., "fix": ..., "free": ...}``."""
    spec = getattr(model, "default_experiment", {}).get("init", "start")
    spec = {"mode": spec} if isinstance(spec, str) else dict(spec)
    return {"mode": spec.get("mode", "start"), "fix": dict(spec.get("fix") or {}),
            "free": tuple(spec.get("free") or ())}


_BLAS = []


def one_blas_thread():
    """A context in which BLAS runs one thread (threadpoolctl's controller, made once)."""
    if not _BLAS:
        from threadpoolctl import ThreadpoolController
        _BLAS.append(ThreadpoolController())
    return _BLAS[0].limit(limits=1, user_api="blas")


def initial_point(model, p, u0, t0=0.0, *, mode=None, start=None, fix=None, free=(),
                  tol=1e-8, hints=True, cyclic=None):
    """Return (x0, z0, info) consistent with ``model``'s equations at time t0.

    ``mode=None`` (and no ``fix``/``free``) takes the model's own initialisation
    (:func:`model_initialization`: the loaders start at static equilibrium that way).

    ``start``: {path: value} extra start values (held in mode "start", guesses in "steady");
    ``fix``: {path: value} values held in mode "steady"; ``free``: state paths or glob
    patterns whose derivative is not forced to zero in "steady" (e.g. the pressures of
    chambers closed by leaking valves, which the load then determines).

    ``cyclic``: in "steady", the states left out of the steady conditions and kept at their
    start (their derivative is free): None (default) those of :func:`cyclic_states` (a
    shaft angle turning at constant speed), False none, or a list of state paths.

    Guesses are one more starting point: when the start from the user's guesses (``guess=``
    on components, ``start`` in "steady") fails, it is solved again with one component's
    guesses dropped at a time (the last added first, at most :data:`GUESS_RETRIES`), then
    all.

    ``hints``: in "steady", when the plain solve fails or looks unphysical
    (:func:`suspicious_start`), try again through the components' hints
    (:meth:`hydroflex.core.Component.steady_hints`: a cylinder's stroke held where the user
    put it, which gives the pressures that hold the load) and keep the better point.
    """
    if mode is None:
        own = model_initialization(model)
        mode = own["mode"]
        if fix is None and not free:
            fix, free = own["fix"], own["free"]
    if mode not in ("start", "steady"):
        raise ModelError(f"init must be 'start' or 'steady', not {mode!r}")
    start = dict(start or {})
    fix = dict(fix or {})
    index = _var_index(model)
    for path in list(start) + list(fix):
        if path not in index:
            raise ModelError(f"model {model.name!r} has no variable {path!r} to initialise")
    held = {}
    if mode == "start":
        held = {fv.path: fv.start for fv in model.variables if fv.start_given}
        held.update(start)
    held.update(fix)
    held_paths = tuple(sorted(held))
    patterns = [free] if isinstance(free, str) else list(free)
    free_paths = _free_states(model, patterns)
    if patterns and not free_paths:
        raise ModelError(f"model {model.name!r}: no state matches free={patterns}")
    cyclic_paths = _cyclic(model, cyclic, mode)
    # the same question has the same answer: a repeated run (open loop vs damped, a sweep
    # over controller gains) does not solve the static equilibrium again
    memo = model.cache.setdefault("initial_points", {})
    key = (mode, held_paths, tuple(float(held[k]) for k in held_paths), free_paths,
           tuple(sorted((k, float(v)) for k, v in start.items())),
           np.asarray(p, float).tobytes(), np.asarray(u0, float).tobytes(), float(t0), tol, hints,
           cyclic_paths)
    if key in memo:
        x0, z0, info = memo[key]
        return x0.copy(), z0.copy(), dict(info)
    guesses = {fv.path: fv.start for fv in (*model.states, *model.algebraics)}
    guesses.update(start)
    solve = lambda held_now, guess: _solve(model, mode, held_now, free_paths, guess, p, u0, t0,
                                           tol, cyclic_paths)
    out, found, error = _attempt(model, mode, solve, held, guesses, start, free_paths, hints)
    # a guess is one more starting point: where the start from it fails, try without it
    unguessed = {fv.path: fv.unguessed for fv in (*model.states, *model.algebraics)
                 if fv.unguessed is not None}
    if mode == "steady":
        unguessed.update({fv.path: fv.start for fv in (*model.states, *model.algebraics)
                          if fv.path in start and fv.path not in unguessed})
    for drop in _guess_groups(unguessed) if error is not None else ():
        again = _attempt(model, mode, solve, held, {**guesses, **{k: unguessed[k] for k in drop}},
                         {k: v for k, v in start.items() if k not in drop}, free_paths, hints)
        if again[2] is None:
            out, found, error = again
            out[2]["guesses_dropped"] = sorted(drop)
            break
    if error is not None:
        raise error
    if found:
        _warn_unphysical(model, found)
    check_algebraic_part(model, out[0], out[1], u0, p, t0)
    out = out[:3]
    if len(memo) >= 64:
        memo.pop(next(iter(memo)))
    memo[key] = out
    return out[0].copy(), out[1].copy(), dict(out[2])


GUESS_RETRIES = 3
"""Components whose guesses a failed start drops one at a time before dropping all."""


def _guess_groups(unguessed):
    """The sets of guessed paths a failed start drops in turn: one component's at a time,
    the last added first (the usual change to a machine that started before), at most
    :data:`GUESS_RETRIES` of them, then all (a start that fails from every one of them
    costs at most GUESS_RETRIES + 2 solves)."""
    groups: dict[str, list] = {}
    for path in unguessed:
        groups.setdefault(path.rpartition(".")[0], []).append(path)
    out = [tuple(g) for g in reversed(groups.values())][:GUESS_RETRIES]
    return out + [tuple(unguessed)] if len(groups) > 1 else out


def _cyclic(model, cyclic, mode) -> tuple:
    """The cyclic state paths a steady start leaves free (see :func:`initial_point`)."""
    if mode != "steady" or cyclic is False:
        return ()
    if cyclic is None or cyclic is True:
        return cyclic_states(model)
    paths = [cyclic] if isinstance(cyclic, str) else list(cyclic)
    states = {fv.path for fv in model.states}
    for path in paths:
        if path not in states:
            raise ModelError(f"model {model.name!r}: cyclic={paths}: {path!r} is not a state "
                             f"(cyclic states found: {list(cyclic_states(model)) or 'none'})")
    return tuple(sorted(paths))


def _attempt(model, mode, solve, held, guesses, start, free_paths, hints):
    """One start from ``guesses``, through the components' hints in "steady": (the point or
    None, what looks unphysical there, the error or None)."""
    try:
        out, error = solve(held, guesses), None
    except InitializationError as err:
        out, error = None, err
    found = []
    if mode == "steady":
        found = None if out is None else suspicious_start(model, out[0], out[1], start,
                                                          set(held), jacobian=out[3])
        if (out is None or found) and hints:
            hinted = _hinted(model, solve, held, guesses, start, free_paths)
            if hinted is not None:
                again = suspicious_start(model, hinted[0], hinted[1], start, set(held),
                                         jacobian=hinted[3])
                if out is None or len(again) < len(found):
                    out, found, error = hinted, again, None
    return out, found or [], error


def _hinted(model, solve, held, guesses, start, free_paths):
    """The steady start through the components' hints (:meth:`Component.steady_hints`): each
    hinted variable whose start the user gave (and none of whose decided variables was
    guessed) held at it first, then released; None if there is no such hint or it fails."""
    index = _var_index(model)
    given = {fv.path for fv in model.variables if fv.start_given or fv.guess_given} | set(start)
    hold = {}
    for path, decided in model.steady_hints:
        if (path in index and path in given and path not in held and path not in free_paths
                and not any(d in given or d in held for d in decided)):
            hold[path] = model.variables[index[path]].start if path not in start \
                else float(start[path])
    if not hold:
        return None
    try:
        first = solve({**held, **hold}, guesses)
        point = dict(zip((fv.path for fv in (*model.states, *model.algebraics)),
                         np.r_[first[0], first[1]]))
        out = solve(held, {**guesses, **point})
    except InitializationError:
        return None
    out[2]["hinted"] = sorted(hold)
    return out


def _likely_cause(model, labels, cyclic):
    """A line naming the likely cause of violated steady conditions and the option to use."""
    ders = [lab[4:-5] for lab in labels if lab.startswith("der(") and lab.endswith(") = 0")]
    cyc = [d for d in cyclic_states(model) if d not in cyclic]
    if cyc:
        return (f"Likely cause: {', '.join(cyc[:3])} appears in no equation but its own "
                "derivative (a cyclic state: a shaft turning at constant speed) and is held "
                "at rest; leave it out of the steady conditions with "
                f"cyclic={cyc[:3]} (or the default cyclic=None).\n")
    if not ders:
        return ""
    return (f"Likely cause: {', '.join(ders[:3])} cannot come to rest at this operating point "
            "(a machine in steady motion, a chamber filled or drained); let it move with "
            f"free={ders[:3]}, or hold a value with fix={{...}}.\n")


def _solve(model, mode, held, free_paths, guesses, p, u0, t0, tol, cyclic=()):
    """One damped Gauss-Newton solve of the initial equations from ``guesses`` ({path:
    value} for the states and algebraic variables) with ``held`` values held: (x0, z0, info,
    the scaled Jacobian of the initial equations at the solution)."""
    held_paths = tuple(sorted(held))
    fun, jac, labels, sx, sz = _problem(model, mode, held_paths, free_paths, cyclic)
    nx, nz = sx.size, sz.size
    if nx + nz == 0:
        return np.zeros(0), np.zeros(0), {"residual": 0.0, "nfev": 0, "mode": mode}, \
            np.zeros((0, 0))
    guess_x = np.array([guesses[fv.path] for fv in model.states], float)
    guess_z = np.array([guesses[fv.path] for fv in model.algebraics], float)
    w0 = np.r_[guess_x / sx, guess_z / sz] if nz else guess_x / sx
    extra = (np.asarray(p, float), np.asarray(u0, float), float(t0),
             np.array([held[k] for k in held_paths], float), guess_x)
    f = lambda v: np.asarray(fun(v, *extra)).ravel()
    J0 = np.asarray(jac(w0, *extra))
    row_scale = 1.0 / np.maximum(np.abs(J0).max(axis=1), 1e-12) if J0.size else np.ones(0)
    r0 = f(w0)
    if not np.all(np.isfinite(r0)):
        bad = [labels[k] for k, v in enumerate(r0) if not np.isfinite(v)]
        raise InitializationError(f"model {model.name!r}: initial equations are not finite at "
                                  "the start values: " + "; ".join(bad[:6]) + ". " + HINT)
    # scipy takes about a second to import: a start found in the memo (a shipped model's own
    # start comes with it from the disk cache, hydroflex.model_cache) never needs it
    from scipy.linalg import lstsq
    from scipy.optimize import least_squares
    # one BLAS thread: the same point whatever the process's BLAS threading (a sweep on Dask
    # workers, which run single-threaded BLAS, equals the serial sweep bit for bit)
    with one_blas_thread():
        sol_x, nfev = w0, 0
        if r0.size and np.max(np.abs(row_scale * r0)) > tol * 1e-3:
            lam = 1e-7                      # pull toward the guess along free directions
            r = lambda v: np.r_[row_scale * f(v), lam * (v - w0)]
            jr = lambda v: np.vstack([row_scale[:, None] * np.asarray(jac(v, *extra)),
                                      lam * np.eye(v.size)])
            sol = least_squares(r, w0, jac=jr, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                max_nfev=400)
            sol_x, nfev = sol.x, int(sol.nfev)
            # polish without the pull toward the guess: minimum-norm Gauss-Newton steps converge
            # onto the solution set nearest to the regularised point
            for _ in range(8):
                r_now = row_scale * f(sol_x)
                if not np.all(np.isfinite(r_now)) or np.max(np.abs(r_now)) <= tol * 1e-3:
                    break
                J = row_scale[:, None] * np.asarray(jac(sol_x, *extra))
                # minimum-norm solution by complete orthogonal factorisation (gelsy: several
                # times faster than the SVD of numpy's lstsq at loader size)
                step = lstsq(J, -r_now, lapack_driver="gelsy", check_finite=False)[0]
                sol_x = sol_x + step
                nfev += 1
    res = row_scale * f(sol_x)
    if res.size and (not np.all(np.isfinite(res)) or np.max(np.abs(res)) > tol):
        worst = np.argsort(-np.abs(res))[:6]
        lines = [f"    {labels[k]}  (scaled residual {res[k]:.3g})" for k in worst
                 if not abs(res[k]) <= tol]
        cause = _likely_cause(model, [labels[k] for k in worst if not abs(res[k]) <= tol],
                              cyclic) if mode == "steady" else ""
        unknowns = [fv.path for fv in (*model.states, *model.algebraics)]
        raise InitializationError(f"model {model.name!r}: no consistent initial point "
                                  f"({mode!r} mode); these equations stay violated:\n"
                                  + "\n".join(lines)
                                  + f"\nThe unknowns solved for: {', '.join(unknowns[:12])}"
                                  + (f" and {len(unknowns) - 12} more" if len(unknowns) > 12
                                     else "")
                                  + (f"; held: {', '.join(held_paths[:12])}" if held_paths
                                     else "") + ".\n" + cause + HINT)
    return (sol_x[:nx] * sx, sol_x[nx:] * sz,
            {"residual": float(np.max(np.abs(res))) if res.size else 0.0, "nfev": nfev,
             "mode": mode}, row_scale[:, None] * np.asarray(jac(sol_x, *extra)))


# an exactly dependent set of rows leaves a singular value at the rounding noise of the SVD,
# about n * eps * s_max (numpy.linalg.matrix_rank's bound); 1000 times that is the
# threshold.  Measured on the loaders' start: their worst block (closed relief valves, 4 x 4)
# sits at 7.5e-9, six orders above it
RANK_MARGIN = 1e3


def _equilibrated(A, sweeps=10):
    """``A`` with rows and columns scaled to unit max norm (Ruiz's iteration): a rank test
    that does not depend on the units of the equations and unknowns."""
    for _ in range(sweeps):
        A = A / np.sqrt(np.maximum(np.abs(A).max(axis=1, keepdims=True), 1e-300))
        A = A / np.sqrt(np.maximum(np.abs(A).max(axis=0, keepdims=True), 1e-300))
    return A


def _algebraic_blocks(model):
    """(values of the unknowns, the Jacobian's entries inside the blocks, the blocks) of the
    algebraic part, made once per model: the unknowns' values as a function of (t, x, z, u,
    p), the entries as a function of (t, x, unknowns, u, p) (the raw equations: small
    expressions), and per block its index array with its entries' (position, row, column)."""
    memo = model.cache.get("algebraic_blocks")
    if memo is None:
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import connected_components
        G, w, values = model.algebraic_part[:3]
        J = ca.jacobian(G, w)
        rows, cols = (np.asarray(a) for a in J.sparsity().get_triplet())
        # rows and unknowns are in matching order (blt_and_tear): the strongly connected
        # components of the incidence graph are the blocks solved one after the other
        incidence = csr_matrix((np.ones(rows.size), (rows, cols)), shape=J.shape)
        _, label = connected_components(incidence, directed=True, connection="strong")
        inside = np.flatnonzero(label[rows] == label[cols])   # entries within a block
        order = np.argsort(label, kind="stable")
        groups = np.split(order, np.flatnonzero(np.diff(label[order])) + 1) if label.size \
            else []
        local = np.empty(label.size, int)          # each unknown's place in its block
        for idx in groups:
            local[idx] = np.arange(idx.size)
        of_entry = label[rows[inside]]
        blocks = []
        for idx in groups:
            sel = np.flatnonzero(of_entry == label[idx[0]])
            blocks.append((idx, sel, local[rows[inside[sel]]], local[cols[inside[sel]]]))
        args = [model.t, model.x, model.z, model.u, model.p]
        fun_w = ca.Function("algebraic_unknowns", args, [values])
        fun_j = ca.Function("algebraic_blocks", [model.t, model.x, w, model.u, model.p],
                            [J.nz[inside.tolist()] if inside.size else ca.SX(0, 1)])
        memo = model.cache["algebraic_blocks"] = (fun_w, fun_j, blocks)
    return memo


def check_algebraic_part(model, x0, z0, u0, p, t0=0.0):
    """InitializationError unless the algebraic part of ``model`` (every equation in its
    unknowns other than the states: derivatives and algebraic variables) is regular at the
    initial point: each block of its block-triangular form (the equations solved together)
    gets a rank check by SVD of its equilibrated Jacobian, singular values below
    ``RANK_MARGIN * n * eps`` of the largest counted as zero.  The error names the dependent
    equations of the first singular block (those in a left null vector) with their
    components, and the unknowns they leave undetermined."""
    part = getattr(model, "algebraic_part", ())
    if not part or part[0].numel() == 0:
        return
    fun_w, fun_j, blocks = _algebraic_blocks(model)
    x0, u0, p = (np.asarray(a, float) for a in (x0, u0, p))
    w = np.asarray(fun_w(float(t0), x0, np.asarray(z0, float), u0, p)).ravel()
    entries = np.asarray(fun_j(float(t0), x0, w, u0, p)).ravel()
    eqs, paths = part[3], part[4]
    for idx, ks, r, c in blocks:
        B = np.zeros((idx.size, idx.size))
        B[r, c] = entries[ks]
        if not np.all(np.isfinite(B)):
            continue        # not judged here: the run reports its non-finite values
        if idx.size == 1:
            if B[0, 0] != 0:
                continue
            u, sv, vt, rank = np.ones((1, 1)), np.zeros(1), np.ones((1, 1)), 0
        else:
            with one_blas_thread():
                u, sv, vt = np.linalg.svd(_equilibrated(B))
            tol = RANK_MARGIN * idx.size * np.finfo(float).eps * max(sv.max(initial=0.0),
                                                                     1e-300)
            rank = int(np.sum(sv > tol))
            if rank == idx.size:
                continue
        names = _names(model)
        dependent = [describe_equation(model, eqs[idx[k]], eqs[idx[k]].res, names)
                     for k in np.flatnonzero(np.linalg.norm(u[:, rank:], axis=1) > 1e-3)]
        loose = [paths[idx[k]] for k in np.flatnonzero(np.linalg.norm(vt[rank:], axis=0)
                                                        > 1e-3)]
        # the variables of these equations that a trivial equation eliminated (an alias of
        # the others): that equation is part of the dependent set too
        solved = set(paths) | {fv.path for fv in (*model.states, *model.params, *model.inputs)}
        texts = " ".join(eqs[idx[k]].text for k in range(idx.size))
        aliased = sorted({path for sym, path in names.items() if path not in solved
                          and re.search(rf"(?<![\w#.]){re.escape(sym)}(?!\d)", texts)})
        raise InitializationError(
            f"model {model.name!r}: the algebraic equations are singular at the initial "
            f"point: the {idx.size} equation(s) solved together for "
            + ", ".join(loose[:8]) + (f" and {len(loose) - 8} more" if len(loose) > 8 else "")
            + f" have rank {rank} of {idx.size}, so they leave those undetermined or "
            "contradict each other. The dependent equations:\n"
            + "\n".join(f"    {d}" for d in dependent[:12])
            + (f"\n    and {len(dependent) - 12} more" if len(dependent) > 12 else "")
            + (f"\nwith {', '.join(aliased[:8])} eliminated through the trivial equation(s) "
               "that relate them to the others (part of the dependent set)" if aliased else "")
            + "\nRemove the redundant one, or replace it by the equation that was meant.")


def free_directions(model, J, rtol=1e-9) -> set:
    """The paths of the unknowns (states, then algebraic variables) that the initial
    equations with Jacobian ``J`` (in the scaled unknowns) leave free: those with a component
    above 1e-3 in a null vector (singular value below ``rtol`` of the largest, or fewer
    equations than unknowns).  There the guess chose the point, not the equations."""
    n = J.shape[1]
    if n == 0:
        return set()
    if J.shape[0] == 0:
        null = np.eye(n)
    else:
        _, sv, vt = np.linalg.svd(J)
        rank = int(np.sum(sv > rtol * max(sv.max(initial=0.0), 1e-300)))
        null = vt[rank:].T
    paths = [fv.path for fv in (*model.states, *model.algebraics)]
    weight = np.linalg.norm(null, axis=1) if null.size else np.zeros(n)
    return {paths[k] for k in range(n) if weight[k] > 1e-3}


def suspicious_start(model, x0, z0, guesses=None, held=(), jacobian=None):
    """Where an initial point looks unphysical: [(path, value, why)].

    - *At its minimum*: a state or algebraic variable within 1e-3 of its scale above its
      declared minimum (a chamber at 0 Pa; the hydraulic floor of
      :func:`hydroflex.components.pressure_floor` is far below that margin).
    - *Far from the guess*: a variable the user guessed (``guesses``, or a start value /
      guess given on the component) that landed more than half the guess plus a tenth of the
      variable's scale (its nominal) away, ``|v - g| > 0.5*|g| + 0.1*scale``, where the
      equations leave a direction free at the point (``jacobian``, the initial equations'
      Jacobian in the scaled unknowns, is rank-deficient: :func:`free_directions`).  Then the
      guesses chose the point among many (a closed chamber's pressure and the stroke it
      holds), and being far from them means the point is probably not the one meant.  An
      isolated equilibrium (the equations decide every unknown near it) is the answer
      wherever the guess was, so it is not reported.  Without ``jacobian`` every far value
      is reported.
    """
    guesses = dict(guesses or {})
    out, far = [], []
    for fv, v in zip((*model.states, *model.algebraics), np.r_[x0, z0]):
        if fv.path in held:
            continue
        if fv.min is not None and v <= fv.min + 1e-3 * fv.scale:
            out.append((fv.path, float(v), f"at its minimum {fv.min:g} {fv.unit}"))
            continue
        g = guesses.get(fv.path, fv.start if (fv.guess_given or fv.start_given) else None)
        if g is not None and abs(v - g) > 0.5 * abs(g) + 0.1 * fv.scale:
            far.append((fv.path, float(v), f"far from the guess {g:g} {fv.unit}"))
    if far and jacobian is not None:
        free = sorted(free_directions(model, jacobian))
        if not free:
            return out
        why = (f"; the equations leave {', '.join(free[:3])}"
               + (f" and {len(free) - 3} more" if len(free) > 3 else "")
               + " free, so the guesses chose the point")
        far = [(path, v, f"{text}{why if k == len(far) - 1 else ''}")
               for k, (path, v, text) in enumerate(far)]
    return out + far


def _warn_unphysical(model, found):
    if found:
        warnings.warn(f"model {model.name!r}: the steady start put "
                      + "; ".join(f"{p} = {v:.4g} ({why})" for p, v, why in found[:6])
                      + (f" and {len(found) - 6} more" if len(found) > 6 else "")
                      + (". A chamber at its minimum pressure holds no load (the equilibrium is "
                         "probably not the one meant). " if any("minimum" in why for *_, why
                                                                 in found) else ". ")
                      + HINT, InitializationWarning, stacklevel=3)

