"""A sweep's results and their storage: :func:`fingerprint` (what must match to resume),
:class:`Store` (``out/``: sweep.json, chunks/*.nc, sweep.nc) and :class:`Results` (the runs
filled chunk by chunk, as one Dataset over (run, time))."""
from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from ..atomic import atomic_write
from ..core import ModelError
from ..experiments import METRIC_SI, scenario
from ..experiments.closed_loop import ClosedLoop
from ..inputs import input_profile
from .settings import RunResult, Settings


def fingerprint(model, s, paths, values) -> str:
    """What must match for ``out/`` to be resumed: model structure, the settings (an open-loop
    :class:`Settings` with its inputs, or a closed-loop :class:`ClosedLoop` with its controller
    and scenario) and the parameter table."""
    if isinstance(s, ClosedLoop):
        ctrl = s.controller()[0]
        cl = s
        desc = {"model": [model.name, [(fv.path, fv.start) for fv in model.params],
                          [fv.path for fv in model.states], [fv.path for fv in model.algebraics]],
                "controller": [ctrl.name, ctrl.Ts, [(q["path"], q["value"]) for q in ctrl.params],
                               [s["path"] for s in ctrl.states], list(ctrl.outputs)],
                "scenario": repr(scenario(cl.scenario)),
                "settings": [cl.machine, cl.scenario, cl.damping, cl.shaping, cl.t_end, cl.dt,
                             list(cl.outputs), cl.variables, sorted(cl.params.items()),
                             json.dumps(cl.sim, sort_keys=True, default=repr)],
                "paths": paths, "values": values.tolist()}
        return hashlib.sha256(json.dumps(desc, default=repr).encode()).hexdigest()
    grid = s.grid
    U = np.concatenate([a.ravel() for a in input_profile(model, s.inputs, grid)])
    desc = {"model": [model.name, [(fv.path, fv.start) for fv in model.params],
                      [fv.path for fv in model.states], [fv.path for fv in model.algebraics],
                      [o[0] for o in model.outputs]],
            "settings": [s.t_end, s.dt, list(s.outputs), s.variables, sorted(s.params.items()),
                         json.dumps(s.sim, sort_keys=True, default=repr)],
            "inputs": hashlib.sha256(U.tobytes()).hexdigest(),
            "paths": paths, "values": values.tolist()}
    return hashlib.sha256(json.dumps(desc, default=repr).encode()).hexdigest()



class Store:
    """``out/``: sweep.json (what the sweep is), chunks/*.nc (finished runs), sweep.nc.

    Each chunk carries the sweep's fingerprint and its runs' parameter values; on resume a
    chunk is used only if they match this sweep (a ``chunks/`` left by another sweep is an
    error, with or without its sweep.json), and an unreadable chunk (truncated, garbage) is
    set aside as ``*.corrupt`` and its runs computed again."""

    def __init__(self, out, fingerprint, manifest):
        self.dir = Path(out)
        self.chunks = self.dir / "chunks"
        self.fingerprint, self.manifest = fingerprint, manifest
        try:
            self.chunks.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ModelError(f"out {self.dir}: cannot create {self.chunks} ({err.strerror})") \
                from None
        path = self.dir / "sweep.json"
        if path.exists():
            try:
                old = json.loads(path.read_text())
            except (ValueError, UnicodeDecodeError) as err:
                self._set_aside(path, err)
                return
            if old.get("fingerprint") != fingerprint:
                differ = [k for k in manifest if old.get(k) != manifest[k]]
                raise ModelError(f"{self.dir} holds a different sweep ("
                                 + (", ".join(f"{k}: {old.get(k)!r} there, {manifest[k]!r} here"
                                              for k in differ) if differ else
                                    "the values, settings or model differ")
                                 + "); give another out directory or remove it")

    def _set_aside(self, path, err):
        aside = path.with_name(path.name + ".corrupt")
        k = 1
        while aside.exists():
            aside, k = path.with_name(f"{path.name}.corrupt{k}"), k + 1
        os.replace(path, aside)
        reason = " ".join(str(err).split())[:200] or type(err).__name__
        warnings.warn(f"sweep: {path} is unreadable ({type(err).__name__}: {reason}); set aside "
                      f"as {aside.name}, its runs are computed again", RuntimeWarning,
                      stacklevel=4)

    def _mismatch(self, part, paths, values, s) -> str | None:
        """Why the chunk ``part`` is not runs of this sweep (None if it is)."""
        fp = part.attrs.get("sweep_fingerprint")
        if fp is not None and fp != self.fingerprint:
            return "its runs have another model, settings or parameter table"
        idx = part["run"].values.astype(int)
        if idx.size and (idx.min() < 0 or idx.max() >= len(values)):
            return f"it holds run {int(idx.max())}, this sweep has {len(values)} runs"
        swept = {c for c in part.coords if part[c].dims == ("run",)} - {"run"}
        if swept != set(paths):
            return (f"it sweeps {sorted(swept)}, this sweep {sorted(paths)}")
        for k, p in enumerate(paths):
            there = part[p].values.astype(float)
            if not np.array_equal(there, values[idx, k]):
                j = int(np.flatnonzero(there != values[idx, k])[0])
                return f"its run {int(idx[j])} has {p} = {there[j]:g}, this sweep's " \
                       f"{values[idx[j], k]:g}"
        if part["time"].size != s.grid.size or not np.allclose(part["time"].values, s.grid,
                                                                rtol=1e-12, atol=0):
            return "its time grid differs"
        missing = [n for n in (*s.outputs, "status", "error", "warning") if n not in part]
        if missing:
            return f"it lacks {missing[0]!r}"
        return None

    def load(self, paths, values, s) -> list[xr.Dataset]:
        """The chunks of this sweep already computed (ModelError for another sweep's)."""
        parts = []
        for f in sorted(self.chunks.glob("runs-*.nc")):
            try:
                with xr.open_dataset(f) as ds:
                    part = ds.load()
                if "run" not in part.dims or "status" not in part:
                    raise ValueError("no runs in it")
            except Exception as err:            # truncated, garbage: not a chunk at all
                self._set_aside(f, err)
                continue
            why = self._mismatch(part, paths, values, s)
            if why:
                raise ModelError(f"{f} is not a chunk of this sweep ({why}); give another out "
                                 f"directory or remove {self.chunks}")
            parts.append(part)
        path = self.dir / "sweep.json"
        if not path.exists():
            with atomic_write(path) as tmp:
                tmp.write_text(json.dumps({"fingerprint": self.fingerprint, **self.manifest},
                                          indent=1))
        return parts

    def save(self, ds: xr.Dataset):
        runs = ds.run.values
        path = self.chunks / f"runs-{runs.min():07d}-{runs.max():07d}.nc"
        ds.attrs["sweep_fingerprint"] = self.fingerprint
        with atomic_write(path) as tmp:     # a chunk file is complete or absent
            ds.to_netcdf(tmp)


class Results:
    """The sweep's results, filled chunk by chunk in run order: outputs (run, output, time),
    status, error and warning per run."""

    def __init__(self, s: Settings, meta, paths, values):
        self.s, self.meta, self.paths, self.values = s, meta, paths, values
        n = len(values)
        self.Y = np.full((n, len(s.outputs), s.grid.size), np.nan)
        self.text = {key: np.full(n, "", dtype=object) for key in ("status", "error", "warning")}
        self.scalars: dict[str, np.ndarray] = {}        # per-run metrics of closed-loop runs
        self.done = np.zeros(n, bool)

    def _scalar(self, name):
        if name not in self.scalars:
            self.scalars[name] = np.full(len(self.values), np.nan)
        return self.scalars[name]

    def add(self, results: list[RunResult]):
        for r in results:
            i = r.index
            self.Y[i] = r.outputs
            self.text["status"][i], self.text["error"][i], self.text["warning"][i] = \
                r.status, r.error, r.warning
            for name, v in r.metrics.items():
                self._scalar(name)[i] = v
            self.done[i] = True

    def add_dataset(self, ds):
        idx = ds.run.values.astype(int)
        for k, name in enumerate(self.s.outputs):
            self.Y[idx, k] = ds[name].values
        for key, arr in self.text.items():
            arr[idx] = ds[key].values.astype(str)
        for name, var in ds.data_vars.items():
            if var.dims == ("run",) and name not in self.text:
                self._scalar(name)[idx] = var.values
        self.done[idx] = True

    def dataset(self, idx=None) -> xr.Dataset:
        """All runs, or the runs ``idx``, as a Dataset over (run, time)."""
        idx = np.arange(len(self.values)) if idx is None else np.asarray(idx, int)
        data = {name: (("run", "time"), self.Y[idx, k],
                       {"units": self.meta[name][0], "long_name": self.meta[name][1]})
                for k, name in enumerate(self.s.outputs)}
        data.update({key: ("run", arr[idx]) for key, arr in self.text.items()})
        data.update({name: ("run", arr[idx], dict(zip(("units", "long_name"),
                                                      METRIC_SI.get(name, ("", name)))))
                     for name, arr in self.scalars.items()})
        coords = {"run": idx, "time": ("time", self.s.grid, {"units": "s"})}
        coords.update({p: ("run", self.values[idx, k]) for k, p in enumerate(self.paths)})
        return xr.Dataset(data, coords=coords)
