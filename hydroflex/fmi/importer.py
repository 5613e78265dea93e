"""FMU import: a Co-Simulation FMU as the sampled controller of a hydroflex plant.

``FMUController(path)`` presents the interface of a :class:`hydroflex.discrete.Controller`
(``Ts``, ``inputs``, ``outputs``, ``params``, ``states``, ``signals``, ``function()``,
``param_values``, ``state_values``, ``simulate``), so it goes where a Controller goes::

    ctrl = FMUController("prop-controller_fmi3.fmu")               # Ts from its DefaultExperiment
    ds = simulate_closed_loop(plant, ctrl, 10.0, connect=PROP_CONNECT, measure=PROP_MEASURE,
                              inputs={"j_tilt": table})

Sample k: the FMU gets the inputs at t_k (measurements and tables), ``doStep(t_k, Ts)``, and its
outputs after the step are the commands held over [t_k, t_k + Ts]. For a sampled FMU (a hydroflex
controller FMU samples at the start of each step) this is exactly its sample at t_k; for a
continuous-time FMU (e.g. a Modelica PI) it is its output at t_k + Ts with the inputs held, an
implicit-Euler-like discretisation at Ts (first order in Ts).

``function()`` is a :class:`casadi.Callback` inside CasADi's graph (the ``mapaccum`` of
:func:`simulate_closed_loop` calls it once per sample, in order). It is a pure function of its
arguments: the discrete "state" ``fmu_state`` is a token naming the FMU state after a sample;
token 0 is the freshly initialised FMU at the call's time (a new run). A call with the token of
the live FMU state just steps; any other token is restored first: from the nearest FMU state
snapshot (``getFMUState`` every ``checkpoint`` samples) by replaying the recorded samples after it.
So a rerun gives the same numbers, and the per-sample fallback and the final point of
:func:`simulate_closed_loop` see the right FMU state; the FMU must support
``canGetAndSetFMUstate``. A new run (token 0) forgets the previous one; :meth:`close` frees the
instance. Not differentiable (no sensitivities through the FMU).
"""
from __future__ import annotations

import re
import shutil
import weakref
from pathlib import Path

import casadi as ca
import numpy as np

from ..core import ModelError
from ..controller import Controller
from ..options import positive, whole


def _release(slave, unzipdir, snapshots):
    for s in list(snapshots.values()):
        try:
            slave.freeFMUState(s)
        except Exception:
            pass
    snapshots.clear()
    for call in (slave.terminate, slave.freeInstance):
        try:
            call()
        except Exception:
            pass
    shutil.rmtree(unzipdir, ignore_errors=True)


class _Step(ca.Callback):
    """step(xd, u, p, t) -> (xd_next, y, s) over the FMU (see the module docstring)."""

    def __init__(self, owner: "FMUController"):
        ca.Callback.__init__(self)
        self.owner = owner
        o = owner
        self.sizes_in = [1, len(o.inputs), len(o.params), 1]
        self.sizes_out = [1, len(o.outputs), len(o.signals)]
        self.construct(f"{o.name}_step", {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 3

    def get_name_in(self, i):
        return ["xd", "u", "p", "t"][i]

    def get_name_out(self, i):
        return ["xd_next", "y", "s"][i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.sizes_in[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.sizes_out[i], 1)

    def eval(self, arg):
        xd, u, p, t = (np.asarray(a, float).ravel() for a in arg)
        token, y = self.owner._sample(xd[0], u, p, float(t[0]))
        return [ca.DM([token]), ca.DM(y), ca.DM(np.r_[u, y])]


class FMUController:
    """A Co-Simulation FMU (FMI 2.0 or 3.0) as a sampled-data controller (module docstring).

    ``Ts`` [s]: the sample time (default: the FMU's DefaultExperiment stepSize); ``name``: the
    controller's name in results (default: the FMU's model name); ``inputs`` / ``outputs``: the
    FMU's Real inputs and outputs (default: all); ``parameters``: the parameters offered for
    ``controller_params`` (default: every tunable or fixed Real parameter; an override of a
    fixed one is set before initialisation, of a tunable one before every step); ``checkpoint``:
    an FMU state snapshot every that many samples (getFMUState costs 2 ms on some FMUs).
    """

    #: the compiled closed-loop engine cannot call back into Python: runs use the CasADi engine
    native = False

    def __init__(self, path, Ts: float | None = None, name: str | None = None, *, inputs=None, outputs=None,
                 parameters=None, checkpoint: int = 100):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        if Ts is not None:              # a given sample time is checked as itself
            Ts = positive("FMUController: Ts", Ts)
        whole("FMUController: checkpoint", checkpoint)
        path = Path(path)
        if not path.exists():
            raise ModelError(f"FMUController: no file {path}")
        md = read_model_description(str(path))
        if md.coSimulation is None:
            raise ModelError(f"FMUController: {path.name} has no Co-Simulation interface")
        if not md.coSimulation.canGetAndSetFMUstate:
            raise ModelError(f"FMUController: {path.name} cannot get and set its FMU state "
                             f"(canGetAndSetFMUstate), which reruns and the per-sample fallback need")
        self.path, self.md = path, md
        self.v3 = md.fmiVersion.startswith("3")
        de = md.defaultExperiment
        if Ts is None:
            step = de.stepSize if de is not None else None
            if step is None:
                raise ModelError(f"FMUController: {path.name} declares no DefaultExperiment stepSize; give Ts")
            try:
                Ts = positive("stepSize", float(step))
            except (ModelError, ValueError):
                raise ModelError(f"FMUController: {path.name} declares DefaultExperiment stepSize = {step!r}, "
                                 f"not a sample time > 0; give Ts") from None
        self.Ts = float(Ts)
        self.name = name or re.sub(r"\W", "_", md.modelName, flags=re.ASCII)
        if not self.name.isidentifier():
            self.name = "fmu_" + self.name
        real = {v.name: v for v in md.modelVariables if v.type in ("Real", "Float64")}

        def pick(kind, names, where):
            avail = [n for n, v in real.items() if v.causality == kind]
            if names is None:
                return avail
            bad = [n for n in names if n not in avail]
            if bad:
                raise ModelError(f"FMUController {path.name}: {bad[0]!r} is not a Real {kind} of the FMU "
                                 f"({where}: {', '.join(avail) or 'none'})")
            return list(names)

        unit = lambda v: v.unit or (getattr(v.declaredType, "unit", None) if v.declaredType is not None else None) or "1"
        self._in = [real[n] for n in pick("input", inputs, "its inputs")]
        self._out = [real[n] for n in pick("output", outputs, "its outputs")]
        params = [n for n in pick("parameter", parameters, "its parameters")
                  if real[n].variability in ("tunable", "fixed")]
        self._par = [real[n] for n in params]
        self.inputs = [dict(name=v.name, unit=unit(v), doc=v.description or "FMU input",
                            default=float(v.start) if v.start is not None else 0.0) for v in self._in]
        self.outputs = [v.name for v in self._out]
        self.params = [dict(path=v.name, value=float(v.start) if v.start is not None else 0.0, unit=unit(v),
                            doc=v.description or "FMU parameter", min=None, max=None,
                            variability=v.variability) for v in self._par]
        self.states = [dict(path="fmu_state", x0=0.0, unit="1",
                            doc="token of the FMU state snapshot (0: initialise)")]
        self.signals = [dict(name=v.name, unit=unit(v), doc=v.description or "FMU input", kind="input")
                        for v in self._in] + \
                       [dict(name=v.name, unit=unit(v), doc=v.description or "FMU output", kind="output")
                        for v in self._out]
        clash = {s["name"] for s in self.signals if [t["name"] for t in self.signals].count(s["name"]) > 1}
        if clash:
            raise ModelError(f"FMUController {path.name}: {sorted(clash)[0]!r} is both an input and an output")
        self._version = 0
        unzipdir = extract(str(path))
        cls = FMU3Slave if self.v3 else FMU2Slave
        self._fmu = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=self.name)
        self._fmu.instantiate()
        self._snapshots: dict[int, object] = {}   # token -> FMU state, every `checkpoint` samples
        self._nodes: dict[int, tuple] = {}         # token -> (parent token, u, p, t) of the sample that made it
        self._current, self._initialised = None, False
        self.checkpoint = int(checkpoint)
        self._finalizer = weakref.finalize(self, _release, self._fmu, unzipdir, self._snapshots)
        self._function = _Step(self)

    # the bookkeeping of a Controller applies unchanged to these lists
    param_values = Controller.param_values
    state_values = Controller.state_values
    simulate = Controller.simulate

    def summary(self) -> str:
        f = lambda items: ", ".join(items) or "-"
        return (f"FMU controller {self.name} ({self.path.name}, FMI {self.md.fmiVersion}, Ts = {self.Ts:g} s): "
                f"inputs {f(i['name'] for i in self.inputs)}; outputs {f(self.outputs)}; "
                f"{len(self.params)} parameters")

    def function(self) -> ca.Function:
        """``step(xd, u, p, t) -> (xd_next, y, s)`` as for a Controller (s = [inputs; outputs])."""
        return self._function

    def close(self):
        """Free the FMU instance, its snapshots and the unzipped files (also done at garbage collection)."""
        self._finalizer()

    # ------------------------------------------------------------------ the FMU calls
    def _call(self, what, fn, *args):
        from fmpy.fmi1 import FMICallException
        try:
            return fn(*args)
        except FMICallException as e:
            raise RuntimeError(f"FMU controller {self.name} ({self.path.name}): {what} failed "
                               f"(status {e.status})") from None

    def _set(self, vars_, values):
        if vars_:
            vrs = [v.valueReference for v in vars_]
            f = self._fmu.setFloat64 if self.v3 else self._fmu.setReal
            self._call("set " + ", ".join(v.name for v in vars_), f, vrs, [float(x) for x in values])

    def _overrides(self, p, kinds):
        pick = [(v, x) for v, q, x in zip(self._par, self.params, p) if q["variability"] in kinds and x != q["value"]]
        return [v for v, _ in pick], [x for _, x in pick]

    def _initialise(self, t, u, p):
        f = self._fmu
        for s in list(self._snapshots.values()):
            self._call("freeFMUState", f.freeFMUState, s)
        self._snapshots.clear()
        if self._initialised:
            self._call("reset", f.reset)
        self._set(*self._overrides(p, ("fixed", "tunable")))
        if self.v3:
            self._call("enterInitializationMode", f.enterInitializationMode, None, t)
        else:
            self._call("setupExperiment", f.setupExperiment, None, t)
            self._call("enterInitializationMode", f.enterInitializationMode)
        self._set(self._in, u)
        self._call("exitInitializationMode", f.exitInitializationMode)
        self._initialised = True

    def _advance(self, parent, u, p, t):
        """One sample from the FMU state of token ``parent`` (the live one): its outputs after it."""
        if parent == 0:
            self._initialise(t, u, p)
        self._set(*self._overrides(p, ("tunable",)))
        self._set(self._in, u)
        self._call(f"doStep at t = {t:.6g} s", self._fmu.doStep, t, self.Ts)

    def _restore(self, token):
        """Bring the FMU to the state of ``token``: the nearest snapshot before it, then the
        recorded samples from there (the same calls, so the same numbers)."""
        if token not in self._nodes:
            raise RuntimeError(f"FMU controller {self.name}: unknown FMU state token {token} (the run that made "
                               f"it was superseded by a new run, or the controller was closed)")
        path, j = [], token
        while j != 0 and j not in self._snapshots:
            path.append(j)
            j = self._nodes[j][0]
        if j:
            self._call("setFMUState", self._fmu.setFMUState, self._snapshots[j])
        for k in reversed(path):
            self._advance(*self._nodes[k])
        self._current = token

    def _sample(self, token, u, p, t):
        token = int(round(token))
        if token == 0:            # a new run: forget the previous one
            self._nodes.clear()
            self._current = 0
        elif token != self._current:
            self._restore(token)
        self._advance(token, u, p, t)
        get = self._fmu.getFloat64 if self.v3 else self._fmu.getReal
        y = np.asarray(self._call("get outputs", get, [v.valueReference for v in self._out]), float) \
            if self._out else np.zeros(0)
        new = len(self._nodes) + 1
        self._nodes[new] = (token, u.copy(), p.copy(), t)
        self._current = new
        if new % self.checkpoint == 0:
            self._snapshots[new] = self._call("getFMUState", self._fmu.getFMUState)
        return new, y
