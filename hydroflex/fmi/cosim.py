"""A co-simulation master over Co-Simulation FMUs (FMI 2.0 and 3.0) through fmpy.

``cosimulate({"Controller": "Controller.fmu", "Drivetrain": "Drivetrain.fmu"},
[("Controller.y", "Drivetrain.tau"), ("Drivetrain.w", "Controller.u_m")], t_end=4.0, step=1e-3,
inputs={"Controller.u_s": (t, w_ref)})`` returns an :class:`xarray.Dataset` over ``time`` with the
variables ``"<fmu>.<variable>"`` (every input and output of every FMU, plus ``record``).

Scheme, at a fixed communication step ``h`` (``t_k = t_start + k h``):

* Initialization Mode: start values, then the table inputs at ``t_start`` and the connections
  swept in ``order`` until the values settle (at most one sweep per FMU), then exit;
* ``method="jacobi"``: every FMU gets the table inputs at ``t_k`` and the connected outputs of
  ``t_k``, then all step;
* ``method="gauss-seidel"``: the FMUs step one after another in ``order`` (default: the order of
  ``fmus``), each after taking its inputs from the FMUs that already stepped (values at
  ``t_k + h``) and from the others (at ``t_k``); put the plant before a feed-through controller.

Outputs are read right after each doStep, never between setting inputs and the next doStep:
the Dymola 2021x FMUs in ``../shared/thirdparty-fmus`` silently ignore an input change in the
following doStep if an output was read after it (their integrators keep their old trajectory;
``tests/test_cosim.py`` would catch that). So a direct feed-through output is the one the FMU
computed with the inputs it stepped from; there is no algebraic-loop iteration at communication
points. Row ``t_k`` of the result holds the outputs at ``t_k`` and the inputs each FMU stepped
from at ``t_k``.

Inputs are held over each communication step (zero-order hold): a table ``(times, values)`` is
interpolated linearly (a repeated time is a step, the right limit is taken) and sampled at ``t_k``.

A sampled controller FMU exported by hydroflex (``export_fmu(controller)``) samples at the start of
its doStep, with the inputs it was given: put it first in ``order`` (Gauss-Seidel) and the plant
gets the command computed from the plant's outputs at ``t_k`` for ``[t_k, t_k + h]``, which is the
zero-order hold of :func:`hydroflex.discrete.simulate_closed_loop` (``h`` = Ts or Ts/k;
``tests/test_fmi_cosim_loader.py``). Its outputs in row ``t_k + h`` are then those it computed at
the last sample before ``t_k + h``.
"""
from __future__ import annotations

import json
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

from ..core import ModelError
from ..options import positive

METHODS = ("jacobi", "gauss-seidel")


class CoSimulationError(RuntimeError):
    """An FMU call failed during co-simulation (the message names the FMU, the call and the time)."""


@dataclass
class _Slave:
    """One instantiated Co-Simulation FMU."""

    name: str
    path: Path
    md: object
    fmu: object
    unzipdir: str
    variables: dict = field(default_factory=dict)   # name -> ScalarVariable

    @property
    def v3(self) -> bool:
        return self.md.fmiVersion.startswith("3")

    def var(self, name: str, where: str):
        v = self.variables.get(name)
        if v is None:
            io = sorted(n for n, x in self.variables.items() if x.causality in ("input", "output"))
            raise ModelError(f"{where}: FMU {self.name!r} has no variable {name!r} "
                             f"(its inputs and outputs: {', '.join(io) or 'none'})")
        if v.type not in ("Real", "Float64"):
            raise ModelError(f"{where}: {self.name}.{name} is {v.type}; only Real/Float64 variables "
                             f"can be connected or recorded")
        return v

    def get(self, vrs):
        return self.fmu.getFloat64(vrs) if self.v3 else self.fmu.getReal(vrs)

    def set(self, vrs, values):
        return self.fmu.setFloat64(vrs, values) if self.v3 else self.fmu.setReal(vrs, values)


def _open(name: str, path) -> _Slave:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = Path(path)
    if not path.exists():
        raise ModelError(f"FMU {name!r}: no file {path}")
    if "." in name or not name:
        raise ModelError(f"FMU name {name!r} must be non-empty and contain no '.'")
    md = read_model_description(str(path))
    if md.coSimulation is None:
        raise ModelError(f"FMU {name!r} ({path.name}) has no Co-Simulation interface")
    if md.fmiVersion not in ("2.0",) and not md.fmiVersion.startswith("3"):
        raise ModelError(f"FMU {name!r}: FMI {md.fmiVersion} is not supported (2.0 or 3.0)")
    unzipdir = extract(str(path))
    cls = FMU3Slave if md.fmiVersion.startswith("3") else FMU2Slave
    fmu = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName=name)
    slave = _Slave(name, path, md, fmu, unzipdir, {v.name: v for v in md.modelVariables})
    try:
        fmu.instantiate()
    except Exception:
        shutil.rmtree(unzipdir, ignore_errors=True)
        raise
    return slave


def _split(ref: str, slaves: dict, where: str):
    name, dot, var = ref.partition(".")
    if not dot or not var:
        raise ModelError(f"{where}: {ref!r} is not '<fmu>.<variable>'")
    if name not in slaves:
        raise ModelError(f"{where}: no FMU {name!r} (FMUs: {', '.join(slaves)})")
    return slaves[name], slaves[name].var(var, where)


def _signal(spec, ref):
    """A function t -> value of a table input (constant, (times, values) table, or callable)."""
    from ..inputs import InputProfile
    return InputProfile.signal(spec, ref)


def read_table(path) -> dict:
    """A CSV input table (a ``time`` column and one column per signal) as {name: (times, values)}."""
    import pandas as pd

    table = pd.read_csv(path)
    if "time" not in table.columns:
        raise ModelError(f"input table {path}: needs a 'time' column")
    t = table["time"].to_numpy(float)
    return {c: (t, table[c].to_numpy(float)) for c in table.columns if c != "time"}


def check_cosim_size(n, columns, span, step):
    """ModelError naming t_end and step if a co-simulation of ``n`` communication steps over
    ``span`` [s] recording ``columns`` variables would not fit in memory (its table, the
    time axis and the Dataset's copy of both: 2 x 8 bytes a value)."""
    from ..integrate import check_result_size
    check_result_size(f"cosimulate: {n + 1:.4g} communication points (t_end - t_start = "
                      f"{span:g} s at step = {step:g} s) of {columns} variable{'s' * (columns != 1)}",
                      16 * (n + 1) * (columns + 1), "use a larger step or a shorter t_end")


def cosimulate(fmus: dict, connections=(), t_end: float | None = None, step: float = 1e-3, *,
               inputs: dict | None = None, start_values: dict | None = None, method="gauss-seidel",
               order=None, t_start: float = 0.0, tolerance: float | None = None, record=()) -> xr.Dataset:
    """Co-simulate ``fmus`` ({name: path}) from t_start to t_end [s] at communication step ``step`` [s].

    ``connections``: pairs ("<fmu>.<output>", "<fmu>.<input>"); ``inputs``: {"<fmu>.<input>":
    constant | (times, values) | callable f(t)}; ``start_values``: {"<fmu>.<variable>": value} set
    before initialisation (parameters, start values); ``method``: "jacobi" or "gauss-seidel";
    ``order``: FMU names in Gauss-Seidel order; ``tolerance``: relative tolerance passed to the
    FMUs (default: their DefaultExperiment's); ``record``: more variables to record.
    """
    if method not in METHODS:
        raise ModelError(f"method must be one of {METHODS}, not {method!r}")
    if not fmus:
        raise ModelError("cosimulate needs at least one FMU")
    positive("step", step)                   # its own message, before "a whole number of steps"
    t_end = float(t_end if t_end is not None else t_start + 1.0)
    from ..integrate import whole_steps
    n = whole_steps(t_end - t_start, step, f"t_end - t_start = {t_end - t_start:g} s must be a "
                    f"positive whole number of communication steps (step = {step:g} s)",
                    1e-9 * max(1.0, abs(t_end)))
    # at least the time and one value a communication point per FMU and recorded variable,
    # before an FMU is opened; _run checks the exact table before it is allocated
    check_cosim_size(n, len(fmus) + len(record), t_end - t_start, step)
    order = list(order or fmus)
    if sorted(order) != sorted(fmus):
        raise ModelError(f"order {order} must name every FMU once: {list(fmus)}")
    slaves: dict[str, _Slave] = {}
    try:
        for name in order:
            slaves[name] = _open(name, fmus[name])
        return _run(slaves, order, connections, inputs or {}, start_values or {}, method, t_start, step,
                    n, tolerance, record)
    finally:
        for s in slaves.values():
            for call in (s.fmu.terminate, s.fmu.freeInstance):
                try:
                    call()
                except Exception:   # already failed or terminated: free what we can
                    pass
            shutil.rmtree(s.unzipdir, ignore_errors=True)


def _run(slaves, order, connections, inputs, start_values, method, t0, h, n, tolerance, record):
    # resolve every name first, so that a typo fails before any simulation
    links = []   # (dst slave, dst vr, src slave, src vr)
    driven = {}
    for k, pair in enumerate(connections):
        try:
            src, dst = pair
        except (TypeError, ValueError):
            raise ModelError(f"connection {k}: expected a pair (source, destination), got {pair!r}") from None
        where = f"connection {src!r} -> {dst!r}"
        s_slave, s_var = _split(src, slaves, where)
        d_slave, d_var = _split(dst, slaves, where)
        if d_var.causality != "input":
            raise ModelError(f"{where}: {dst} is not an input (causality {d_var.causality})")
        if dst in driven:
            raise ModelError(f"{where}: {dst} is already driven by {driven[dst]}")
        driven[dst] = src
        links.append((d_slave, d_var.valueReference, s_slave, s_var.valueReference))
    tables = []
    for ref, spec in inputs.items():
        slave, var = _split(ref, slaves, f"input {ref!r}")
        if var.causality != "input":
            raise ModelError(f"input {ref!r}: {ref} is not an input (causality {var.causality})")
        if ref in driven:
            raise ModelError(f"input {ref!r}: {ref} is already driven by {driven[ref]}")
        driven[ref] = "a table"
        tables.append((slave, var.valueReference, _signal(spec, ref)))
    starts = [(*_split(ref, slaves, f"start value {ref!r}"), float(v)) for ref, v in start_values.items()]
    names = [f"{s.name}.{v.name}" for s in slaves.values() for v in s.md.modelVariables
             if v.causality in ("input", "output") and v.type in ("Real", "Float64")]
    names += [r for r in record if r not in names]
    cols = {}    # (slave name, vr) -> column
    read = {}    # slave name -> value references read after each step (everything but inputs)
    for j, ref in enumerate(names):
        slave, var = _split(ref, slaves, f"record {ref!r}")
        cols[slave.name, var.valueReference] = j
        if var.causality != "input":
            read.setdefault(slave.name, []).append(var.valueReference)
    for _, _, s_slave, s_vr in links:
        if s_vr not in read.setdefault(s_slave.name, []):
            read[s_slave.name].append(s_vr)
    value = {}   # (slave name, vr) -> last value read from or set into an FMU
    t = t0

    def call(slave, what, fn, *args):
        from fmpy.fmi1 import FMICallException
        try:
            return fn(*args)
        except FMICallException as e:
            raise CoSimulationError(f"FMU {slave.name!r}: {what} failed at t = {t:.6g} s (status {e.status})") from None

    def get(slave):
        vrs = read.get(slave.name, [])
        if vrs:
            value.update(zip(((slave.name, vr) for vr in vrs), call(slave, "get", slave.get, vrs)))

    def set_inputs(slave, tk):
        """Give ``slave`` its table inputs at tk and its connected inputs (last values read)."""
        vrs = [vr for s, vr, _ in tables if s is slave] + [d for s, d, _, _ in links if s is slave]
        vals = [f(tk) for s, _, f in tables if s is slave] + \
               [value[src.name, s_vr] for s, _, src, s_vr in links if s is slave]
        if vrs:
            call(slave, "set inputs", slave.set, vrs, vals)
            value.update(zip(((slave.name, vr) for vr in vrs), vals))

    for slave, var, v in starts:
        call(slave, f"set start value of {var.name}", slave.set, [var.valueReference], [v])
    for s in slaves.values():
        if s.v3:
            call(s, "enterInitializationMode", s.fmu.enterInitializationMode, tolerance, t0, t0 + n * h)
        else:
            call(s, "setupExperiment", s.fmu.setupExperiment, tolerance, t0, t0 + n * h)
            call(s, "enterInitializationMode", s.fmu.enterInitializationMode)
    # in Initialization Mode, sweep the connections until the values settle (direct feed-through)
    for s in slaves.values():
        get(s)
    for _ in range(len(slaves)):
        before = dict(value)
        for name in order:
            set_inputs(slaves[name], t0)
            get(slaves[name])
        if value == before:
            break
    for s in slaves.values():
        call(s, "exitInitializationMode", s.fmu.exitInitializationMode)
        get(s)
    check_cosim_size(n, len(names), n * h, h)
    data = np.full((n + 1, len(names)), np.nan)
    wall = _time.perf_counter()
    in_cols = {name: [(key, j) for key, j in cols.items() if key[0] == name and key[1] not in read.get(name, [])]
               for name in order}
    out_cols = [(key, j) for key, j in cols.items() if key[1] in read.get(key[0], [])]
    for k in range(n + 1):
        t = t0 + k * h
        for key, j in out_cols:          # outputs (and recorded locals) at t_k
            data[k, j] = value[key]
        if method == "jacobi":           # everybody steps from the values of t_k
            for name in order:
                set_inputs(slaves[name], t)
        for name in order:
            s = slaves[name]
            if method == "gauss-seidel":  # from the values of those that already stepped
                set_inputs(s, t)
            for key, j in in_cols[name]:  # the inputs it steps from
                data[k, j] = value.get(key, np.nan)
            if k == n:
                continue
            result = call(s, "doStep", s.fmu.doStep, t, h)
            if s.v3 and result[1]:
                raise CoSimulationError(f"FMU {s.name!r} requested termination at t = {t + h:.6g} s")
            if method == "gauss-seidel":
                get(s)
        if method == "jacobi" and k < n:
            for s in slaves.values():
                get(s)
    wall = _time.perf_counter() - wall
    ds = xr.Dataset(coords={"time": ("time", t0 + h * np.arange(n + 1), {"units": "s"})})
    for j, ref in enumerate(names):
        slave, var = _split(ref, slaves, "record")
        ds[ref] = ("time", data[:, j], {"units": _unit(var), "description": var.description or "",
                                          "causality": var.causality})
    ds.attrs.update(method=method, step=h, wall_time=wall, order=json.dumps(order),
                    connections=json.dumps([list(c) for c in connections]),
                    fmus=json.dumps({s.name: s.path.name for s in slaves.values()}))
    return ds


def _unit(var) -> str:
    if var.unit:
        return var.unit
    dt = var.declaredType
    return (getattr(dt, "unit", None) or "") if dt is not None else ""
