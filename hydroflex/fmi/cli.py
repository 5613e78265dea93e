"""``hydroflex export`` and ``hydroflex crosscheck``: register them with :func:`register_cli`.

Both take a shipped model (``hydroflex models``: rig, loader-prop, loader-digital), a model
reference (``FILE.py:FUNCTION``, ``package.module:FUNCTION``) or a shipped discrete controller (``hydroflex.fmi.SHIPPED_CONTROLLERS``: prop-controller, digital-controller)."""
from __future__ import annotations

import json
import sys

from ..atomic import atomic_write, check_output
from ..core import ModelError
from ..options import positive_float
from .platforms import PLATFORM_CHOICES


def _fmi(value: str) -> str:
    v = {"2": "2.0", "3": "3.0", "2.0": "2.0", "3.0": "3.0"}.get(value)
    if v is None:
        raise ModelError(f"--fmi must be 2 or 3, not {value!r}")
    return v


def _is_controller(name: str) -> bool:
    from .controller import SHIPPED_CONTROLLERS
    return name in SHIPPED_CONTROLLERS


def _load(name: str):
    from ..models import load_model
    from .controller import SHIPPED_CONTROLLERS
    try:
        return load_model(name)
    except ModelError as err:
        raise ModelError(f"{err}; shipped controllers: {sorted(SHIPPED_CONTROLLERS)}") from None


def cmd_export(args):
    from .bridge import export_model

    check_output(args.out, "--out", suffixes=(".fmu",))
    if _is_controller(args.model):
        from .controller import load_controller, spec_from_controller
        from .export import export_fmu
        if args.output or args.parameter:
            raise ModelError(f"{args.model}: --output and --parameter are for plant models; a controller FMU "
                             f"exposes all its outputs and parameters")
        path = export_fmu(spec_from_controller(load_controller(args.model)), args.out, _fmi(args.fmi), args.kind,
                          args.cs_solver, args.platform)
        print(f"{args.model}: wrote {path} (FMI {_fmi(args.fmi)}, {args.kind})")
        return
    try:
        path = export_model(_load(args.model), args.out, _fmi(args.fmi), args.kind, outputs=args.output,
                            parameters=args.parameter, cs_solver=args.cs_solver, platform=args.platform)
    except ValueError as err:
        raise ModelError(str(err)) from None
    print(f"{args.model}: wrote {path} (FMI {_fmi(args.fmi)}, {args.kind})")


def cmd_crosscheck(args):
    from .crosscheck import crosscheck, crosscheck_controller

    if args.json:
        check_output(args.json, "--json")
    try:
        if _is_controller(args.model):
            if args.dt is not None:
                raise ModelError("--dt is for plant models (a controller is compared at its samples)")
            summary = crosscheck_controller(args.model, fmi_versions=[_fmi(v) for v in args.fmi or ["2", "3"]],
                                            kinds=args.kind or ["me", "cs"], cs_step=args.cs_step,
                                            t_end=2.0 if args.t_end is None else args.t_end)
        else:
            _load(args.model)          # an unknown name: the error lists the models and controllers
            summary = crosscheck(args.model, fmi_versions=[_fmi(v) for v in args.fmi or ["2", "3"]],
                                 kinds=args.kind or ["me", "cs"],
                                 cs_step=1e-3 if args.cs_step is None else args.cs_step,
                                 t_end=args.t_end, dt=args.dt, cs_solver=args.cs_solver)
    except ValueError as err:
        raise ModelError(str(err)) from None
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json:
        with atomic_write(args.json) as tmp:
            tmp.write_text(text + "\n")
    for hint in summary.get("hints", []):
        print(f"hint: {hint}", file=sys.stderr)
    if not summary["ok"]:
        raise SystemExit(1)


CS_SOLVER_HELP = ("Co-Simulation solver in the FMU: bdf (SUNDIALS IDAS with KLU, linked statically into the FMU) or "
                  "sdirk4 (embedded); default: bdf where the static SUNDIALS/KLU can be built (cmake, Debian "
                  "sources), else sdirk4")


def register_cli(subparsers) -> None:
    """Add the ``export`` and ``crosscheck`` commands to an argparse subparsers object."""
    e = subparsers.add_parser("export", help="export a shipped model or controller as an FMU")
    e.add_argument("model", help="shipped model name (hydroflex models), model reference FILE.py:FUNCTION "
                                 "or controller (prop-controller, "
                                 "digital-controller)")
    e.add_argument("--fmi", default="2", choices=["2", "3"], help="FMI version")
    e.add_argument("--kind", default="both", choices=["me", "cs", "both"], help="Model Exchange, Co-Simulation or both")
    e.add_argument("--out", required=True, metavar="FILE.fmu")
    e.add_argument("--output", action="extend", nargs="+", metavar="NAME",
                   help="outputs or variable paths to expose (default: the declared outputs)")
    e.add_argument("--parameter", action="extend", nargs="+", metavar="PATH",
                   help="parameters to expose as tunable (default: all)")
    e.add_argument("--cs-solver", choices=["bdf", "sdirk4"], default=None, help=CS_SOLVER_HELP)
    e.add_argument("--platform", choices=list(PLATFORM_CHOICES), default=None,
                   help="binaries: linux (gcc), windows (mingw-w64 cross compiler x86_64-w64-mingw32-gcc), all, or "
                        "auto: linux and every platform whose compiler is found (default; $HYDROFLEX_FMU_PLATFORM "
                        "changes it). The BDF solver's Windows binary links SUNDIALS/KLU cross-built once (cmake, make)")
    e.set_defaults(func=cmd_export)
    c = subparsers.add_parser("crosscheck", help="export, run the FMUs through fmpy and compare with the native solver")
    c.add_argument("model", help="shipped model name (hydroflex models), model reference FILE.py:FUNCTION "
                                 "or controller (prop-controller, "
                                 "digital-controller: compared with Controller.simulate)")
    c.add_argument("--fmi", action="extend", nargs="+", choices=["2", "3"], help="FMI versions (default: 2 3)")
    c.add_argument("--kind", action="extend", nargs="+", choices=["me", "cs"], help="kinds (default: me cs)")
    c.add_argument("--cs-step", type=positive_float, default=None,
                   help="CS communication step [s] (default 1 ms; for a controller Ts/2)")
    c.add_argument("--t-end", type=positive_float, default=None,
                   help="end time [s] (default: the model's; for a controller 2 s)")
    c.add_argument("--dt", type=positive_float, default=None,
                   help="output step [s] (default: the model's)")
    c.add_argument("--cs-solver", choices=["bdf", "sdirk4"], default=None, help=CS_SOLVER_HELP)
    c.add_argument("--json", metavar="FILE", help="also write the summary to FILE")
    c.set_defaults(func=cmd_crosscheck)
