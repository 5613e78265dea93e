"""Compile: turn a component hierarchy into one small semi-explicit index-1 DAE.

A pipeline of passes, one module each, each a function from one structure
(:mod:`~hydroflex.compile.base`) to the next (the stages are logged in ``CompiledModel.log``):

1. flatten      (:mod:`.flatten`) every variable, parameter and equation by dotted path;
                connection sets give across-equalities and through-sums; an unconnected
                port's through variables are 0; unconnected signal inputs become model inputs
2. aliases      (:mod:`.aliases`) ``a = b``, ``a = -b`` and ``a = f(parameters)`` are
                substituted away
3. structure    (:mod:`.index`) bipartite matching; an under-/over-determined or structurally
                singular model is reported with the equations and variables involved
                (Dulmage-Mendelsohn); index: Pantelides' algorithm differentiates the
                constraint equations that need it
4. states       (:mod:`.states`) static state selection (dummy derivatives): a matroid-greedy
                choice of states, preferring variables with user-given start values and the
                model's own states
5. BLT/tearing  (:mod:`.blt`, :mod:`.linear`) block-lower-triangular ordering; scalar and
                small linear blocks are solved explicitly; a large linear block (a multibody
                chain's accelerations and constraint forces) is solved by a sparse LU in the
                generated code (``linear_blocks="eliminate"``, :mod:`hydroflex.eliminate`) or
                left to IDAS (``"solver"``), or either by an estimate of their cost
                (``"auto"``, the default); nonlinear blocks are torn, their residuals stay
                implicit
6. assembly     (:mod:`.assemble`) the :class:`CompiledModel` (:mod:`.model`)

The result is ``der(x) = ode(t,x,z,u,p)``, ``0 = alg(t,x,z,u,p)`` with every original variable
available as an expression of ``(t, x, z, u, p)``.  :func:`compile_model` runs the passes
(:mod:`.pipeline`); :func:`compile_reference` (:mod:`.reference`) runs them with the
one-at-a-time reference stages, the tests' oracle.  This module only re-exports.
"""
from .base import (DEFAULT_NOMINALS, LINEAR_BLOCK_MODES, PIVOT_CHECK_POINTS, Equation,
                   FlatVar, StructureError, check_linear_blocks)
from .model import (CompiledModel, check_param_map, start_fingerprint, start_instances,
                    steady_hints)
from .pipeline import compile_model
from .reference import compile_reference

__all__ = ["CompiledModel", "StructureError", "compile_model", "compile_reference",
           "check_param_map", "check_linear_blocks", "start_fingerprint", "start_instances",
           "steady_hints", "FlatVar", "Equation", "LINEAR_BLOCK_MODES", "PIVOT_CHECK_POINTS",
           "DEFAULT_NOMINALS"]
