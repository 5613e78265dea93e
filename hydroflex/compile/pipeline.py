"""The compiler's passes in order (:func:`run_passes`) and :func:`compile_model`, which caches
the result on the System while its structure and start values stay the same."""
from __future__ import annotations

import time as _time
import weakref

from ..core import Component
from ..progress import stage
from .aliases import eliminate_aliases
from .assemble import assemble
from .base import AliasFree, Options, check_linear_blocks
from .blt import sort_and_solve
from .flatten import flatten
from .index import reduce_index
from .model import CompiledModel, source_is_current, start_fingerprint, start_instances
from .states import select_states


def run_passes(system: Component, options: Options, *, alias_pass=None,
               differentiate_rows=None, solve_blocks=None,
               resolve_results=None) -> CompiledModel:
    """``system`` through every pass: flatten, aliases, structure and index, states, BLT and
    tearing, assembly.  The keyword arguments swap in another variant of a stage (the
    reference stages, :mod:`hydroflex.compile.reference`); None: the batched one."""
    flat = flatten(system)
    n_eq0 = len(flat.eqs)
    af = (alias_pass or eliminate_aliases)(flat) if options.alias else \
        AliasFree(flat, {}, flat.log)
    ir = reduce_index(af, differentiate_rows)
    ss = select_states(ir)
    sv = sort_and_solve(ss, options, solve_blocks)
    model = assemble(sv, system, options, resolve_results)
    model.stats["equations"] = n_eq0
    model.stats["linear_blocks"] = sv.block_report
    model.stats["linear_blocks_resolved"] = sv.resolved
    if options.linear_blocks == "auto":
        model.stats["linear_block_choices"] = sv.block_choices
    return model


def compile_model(system: Component, *, alias: bool = True, max_linear_block: int = 8,
                  linear_blocks: str = "auto") -> CompiledModel:
    """Compile ``system``; cached on it and always current.

    ``linear_blocks``: what becomes of a linear block larger than ``max_linear_block`` (the
    multibody accelerations and constraint forces): ``"eliminate"`` solves it in the generated
    code by a sparse LU whose pivots are chosen at the start values
    (:func:`hydroflex.eliminate.sparse_lu_solve`), so the solver never sees it; ``"solver"``
    leaves its unknowns to IDAS as algebraic variables; ``"auto"`` (default) decides per
    block by :class:`hydroflex.eliminate.BlockEstimate`: eliminated while
    ``min(derivative rows, unknowns read) x LU operations / block size`` is at most
    :data:`hydroflex.eliminate.AUTO_WORK_PER_UNKNOWN` (170: the loaders' mechanism block, 111,
    and GBE chains up to 22 elements, 166, are eliminated; longer chains, 40 elements: 337,
    stay with the solver, where they run 2x faster).  ``model.stats["linear_block_choices"]``
    and :meth:`CompiledModel.summary` give each block's figures and the choice.

    The cache is keyed by the System's structure and start values (:func:`start_fingerprint`):
    after ``add``/``connect``/``set_start(...)`` the next call compiles again.  A parameter
    value changed on the System (``s.o.set(A=...)``, ``s.o.A = ...``) needs no recompilation
    (parameters are CasADi symbols): the cached model takes the new value.
    """
    if not isinstance(system, Component):
        raise TypeError(f"compile_model(system): expected a System, not {type(system).__name__} "
                        f"{str(system)[:60]!r}" + ("; a shipped model by name: "
                                                   "hydroflex.load_model(name)"
                                                   if isinstance(system, str) else ""))
    key = (alias, max_linear_block, check_linear_blocks(linear_blocks))
    cached = system.__dict__.get("_compiled")
    if cached is not None and cached.stats.get("key") == key:
        src = cached.cache.get("source")
        if src is not None and source_is_current(system, src):
            return cached.take_parameters(src)      # the start values just checked
    t0 = _time.perf_counter()
    with stage(f"compiling {system.name}"):
        model = run_passes(system, Options(alias, max_linear_block, linear_blocks))
    model.stats.update(seconds=_time.perf_counter() - t0, key=key)
    params = {vi.sym.name(): vi for vi in system.declared() if vi.kind == "parameter"}
    instances = start_instances(system)
    model.cache["source"] = {"system": weakref.ref(system),
                             "starts": start_fingerprint(system, instances),
                             "start_instances": instances,
                             "params": [params[fv.sym.name()] for fv in model.params]}
    system.__dict__["_compiled"] = model
    return model
