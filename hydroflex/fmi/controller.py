"""Discrete controllers as FMUs: a :class:`~hydroflex.discrete.Controller` -> :class:`ExportSpec`.

A controller is exported with its sampled part only (no continuous states)::

    spec = spec_from_controller(prop_controller())        # or export_fmu(prop_controller(), path)
    export_fmu(spec, "prop.fmu", "3.0", "both")

* inputs: the controller's inputs (measurements, joysticks), with their units; start = the
  input's ``default`` (0 if it has none); sampled at the sample instants;
* outputs: its commands, ``variability="discrete"``: updated at each sample instant
  ``t_k = t_start + k*Ts`` and held in between (zero-order hold, as :func:`simulate_closed_loop`
  holds them for the plant). Before the first sample (in Initialization Mode) they show what the
  first sample will give with the present inputs;
* tunable parameters: the controller's parameters by path (``k_PL``, ``hp.tau``), with bounds;
* locals: the discrete states (``initial="exact"``: settable before initialization, as
  ``controller_init``) and the recorded internal signals (``PL``, ``hp``, ...; a signal named like
  a state is not repeated).

Model Exchange: the samples are time events (``nextEventTime`` = the next sample), taken in
Event Mode (``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates``). Co-Simulation: ``doStep``
takes the samples in [t, t + h) with the inputs set before it (any communication step: h = Ts,
Ts/k or k*Ts); a sample at t + h is left to the next step, which starts with the new inputs. So
a master that steps the controller first and the plant next reproduces the sampled loop of
:func:`hydroflex.discrete.simulate_closed_loop` (``tests/test_fmi_controller.py``).
"""
from __future__ import annotations

import casadi as ca

from ..core import ModelError
from ..controller import Controller
from .spec import DiscretePart, ExportSpec, VariableInfo

# the shipped controllers by name: (module, factory, keyword arguments, description)
SHIPPED_CONTROLLERS = {
    "prop-controller": ("hydroflex.machines.controllers", "prop_controller", {"damping": True},
                        "the proportional machine's controller (thesis eq. 6.3): spool commands from the "
                        "joysticks with tilt load-pressure feedback; k_PL = 0 is the open loop"),
    "digital-controller": ("hydroflex.machines.controllers", "digital_controller", {"damping": True},
                           "the digital machine's pump and valve controller (thesis ch. 6.2) with the "
                           "vibration feedback of eq. 6.5; k_vib = 0 is the undamped machine"),
}


def load_controller(name: str) -> Controller:
    """A shipped controller by name (``SHIPPED_CONTROLLERS``: prop-controller, digital-controller)."""
    import importlib

    if name not in SHIPPED_CONTROLLERS:
        raise ModelError(f"no shipped controller {name!r}; the controllers are {sorted(SHIPPED_CONTROLLERS)}")
    module, factory, kw, _ = SHIPPED_CONTROLLERS[name]
    return getattr(importlib.import_module(module), factory)(**kw)


def spec_from_controller(ctrl: Controller, *, params=None, init=None, name=None, description=None,
                         t_end: float = 10.0) -> ExportSpec:
    """The ExportSpec of a discrete controller (module docstring).

    ``params`` / ``init``: {path: value} start values of the parameters / discrete states
    (default: the controller's); ``name``: the FMU's model name (default: the controller's).
    """
    if not isinstance(ctrl, Controller):
        raise ModelError(f"spec_from_controller needs a hydroflex.discrete.Controller, not {type(ctrl).__name__}")
    f = ctrl.function()
    pv, xv = ctrl.param_values(params), ctrl.state_values(init)
    t = ca.SX.sym("t")
    u = ca.vertcat(*[ca.SX.sym(i["name"]) for i in ctrl.inputs]) if ctrl.inputs else ca.SX(0, 1)
    p = ca.vertcat(*[ca.SX.sym(q["path"]) for q in ctrl.params]) if ctrl.params else ca.SX(0, 1)
    xd = ca.vertcat(*[ca.SX.sym(s["path"]) for s in ctrl.states])
    nxt, y, sig = f(xd, u, p, t)
    signals = {s["name"]: (k, s) for k, s in enumerate(ctrl.signals)}
    taken = {i["name"] for i in ctrl.inputs} | {q["path"] for q in ctrl.params} | \
        {s["path"] for s in ctrl.states} | set(ctrl.outputs)
    local = [(k, s) for k, s in enumerate(ctrl.signals) if s["kind"] not in ("input", "output")
             and s["name"] not in taken]
    vec = lambda xs: ca.vertcat(*xs) if xs else ca.SX(0, 1)
    d = DiscretePart(
        Ts=ctrl.Ts, xd=xd, next=nxt, out=y, signals=vec([sig[k] for k, _ in local]),
        states=[VariableInfo(s["path"], s["unit"], s["doc"] or "discrete state", float(v))
                for s, v in zip(ctrl.states, xv)],
        outputs=[VariableInfo(o, signals[o][1]["unit"], signals[o][1]["doc"]) for o in ctrl.outputs],
        signal_info=[VariableInfo(s["name"], s["unit"], s["doc"] or "signal") for _, s in local])
    inputs = [VariableInfo(i["name"], i["unit"], i["doc"] or "controller input",
                           float(i["default"]) if i["default"] is not None else 0.0) for i in ctrl.inputs]
    parameters = [VariableInfo(q["path"], q["unit"], q["doc"] or "controller parameter", float(v), 1.0,
                               q["min"], q["max"]) for q, v in zip(ctrl.params, pv)]
    empty = ca.SX(0, 1)
    text = description or f"discrete controller {ctrl.name}"
    return ExportSpec(
        name=name or ctrl.name, t=t, x=empty, z=empty, u=u, p=p, ode=empty, alg=empty, out=empty,
        states=[], algebraics=[], inputs=inputs, parameters=parameters, outputs=[],
        description=f"{text}; sampled at Ts = {ctrl.Ts:g} s (outputs held between samples)",
        stop_time=float(t_end), step_size=float(ctrl.Ts), tolerance=1e-6, discrete=d)
