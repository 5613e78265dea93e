"""From a compiled hydroflex model to the exporter's :class:`ExportSpec` (and to an FMU)."""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from ..compile import CompiledModel, compile_model
from ..core import Component, ModelError
from .spec import ExportSpec, VariableInfo


def _info(fv, name=None) -> VariableInfo:
    return VariableInfo(name or fv.path, fv.unit, fv.doc, float(fv.start), fv.scale, fv.min,
                        fv.max)


def spec_from_model(model, *, outputs=None, parameters=None, t_end=None, dt=None,
                    tolerance=1e-6) -> ExportSpec:
    """An ExportSpec of a System or CompiledModel.

    ``outputs``: names of declared outputs and/or variable paths to expose (default: the
    declared outputs, or every state if none are declared); ``parameters``: parameter paths
    to expose as tunable (default: all). Inputs are the model's inputs.
    """
    if isinstance(model, Component):
        de = dict(model.__dict__.get("default_experiment", {}))
        model = compile_model(model)
    else:
        de = dict(model.default_experiment)
    assert isinstance(model, CompiledModel)
    declared = {n: (model.out_exprs[k], u, d) for k, (n, u, d) in enumerate(model.outputs)}
    by_path = {fv.path: (k, fv) for k, fv in enumerate(model.variables)}
    names = list(outputs) if outputs is not None else (list(declared) or
                                                        [fv.path for fv in model.states])
    out_exprs, out_info = [], []
    for name in names:
        if name in declared:
            e, unit, doc = declared[name]
            out_info.append(VariableInfo(name, unit, doc or name))
        elif name in by_path:
            k, fv = by_path[name]
            e = model.var_exprs[k]
            out_info.append(VariableInfo(name, fv.unit, fv.doc, nominal=fv.scale))
        else:
            raise ModelError(f"model {model.name!r} has no output or variable {name!r} to export")
        out_exprs.append(e)
    p_all = list(model.params)
    if parameters is not None:
        keep = set(parameters)
        unknown = keep - {fv.path for fv in p_all}
        if unknown:
            raise ModelError(f"model {model.name!r} has no parameter {sorted(unknown)[0]!r}")
    else:
        keep = {fv.path for fv in p_all}
    # parameters not exposed are substituted by their current values
    hidden = [(fv.sym, fv.start) for fv in p_all if fv.path not in keep]
    shown = [fv for fv in p_all if fv.path in keep]

    def fixp(e):
        if not hidden:
            return e
        return ca.substitute(e, ca.vertcat(*[s for s, _ in hidden]),
                             ca.DM([v for _, v in hidden]))
    vec = lambda xs: ca.vertcat(*xs) if xs else ca.SX(0, 1)
    return ExportSpec(
        name=model.name, t=model.t, x=model.x, z=model.z, u=model.u,
        p=vec([fv.sym for fv in shown]), ode=fixp(model.ode), alg=fixp(model.alg),
        out=fixp(vec(out_exprs)), states=[_info(fv) for fv in model.states],
        algebraics=[_info(fv) for fv in model.algebraics],
        inputs=[_info(fv) for fv in model.inputs], parameters=[_info(fv) for fv in shown],
        outputs=out_info, description=model.description,
        stop_time=float(t_end or de.get("t_end", 10.0)), step_size=float(dt or de.get("dt", 1e-3)),
        tolerance=tolerance)


def export_model(model, path, fmi_version="2.0", kind="both", *, outputs=None, parameters=None,
                 **kw) -> Path:
    """Export a System or CompiledModel as an FMU (see :func:`hydroflex.fmi.export_fmu`)."""
    from .export import export_fmu
    return export_fmu(spec_from_model(model, outputs=outputs, parameters=parameters, **kw), path,
                      fmi_version, kind)
