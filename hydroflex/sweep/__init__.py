"""Parameter sweeps: one compiled model, many runs, one Dataset over ``(run, time)``.

    ds = sweep("rig", grid={"orifice.A": [5e-6, 1e-5, 2e-5]}, t_end=2.0, dt=1e-3)
    ds["x"].sel(run=ds["orifice.A"] == 1e-5)          # or ds.set_index(run="orifice.A")

Build once, solve many: the model is compiled once (once per worker process), a swept parameter
is a value of the CasADi parameter vector ``p`` of the cached integrator, and every run is
initialised by :func:`hydroflex.initialize.initial_point`, as in :func:`hydroflex.simulate`.

A thesis experiment on a loader under its controller sweeps the same way (closed loop,
:func:`hydroflex.discrete.simulate_closed_loop`), with the scenario metrics per run::

    ds = sweep("loader-digital", "lift-tilt", grid={"digital.k_vib": [0.5e-10, 1e-10, 2e-10],
                                                    "load.m": [100.0, 200.0],
                                                    "init.boom_joint.phi_rel": [-0.35, 0.0]})
    ds["rms_azimuth"]                                  # along run, next to status and error

Paths: plant parameters, controller parameters prefixed by the controller's name (or
``controller.``), values held by the static initialisation prefixed by ``init.``. The
controller object is kept per process, so the closed loop it compiles on the plant
(``model.cache``) is built once per process or worker and reused by every later run.

Designs beyond grids (:mod:`~hydroflex.sweep.designs`): ``samples=latin_hypercube(ranges, n,
seed)``, ``sobol_design`` or ``saltelli_design`` over ``{path: (lo, hi[, "log"])}``; the
first- and total-order Sobol' indices of a per-run metric over a Saltelli sweep:
:func:`~hydroflex.sweep.sensitivity.sobol_indices` (scipy's estimators and bootstrap)::

    design = saltelli_design({"load.m": (50, 200), "prop.k_PL": (6e-8, 2.4e-7, "log")}, 64, 1)
    table = sobol_indices(sweep("loader-prop", "lift-tilt", samples=design), "rms_late")

Executors (results do not depend on the executor or the number of workers):

- ``serial``: in this process, one run after another: the runs of a chunk go through the
  integrator :func:`simulate` uses as one CasADi map, their outputs evaluated
  without building a Dataset per run; a run that does not come out finite is
  re-run alone through :func:`simulate`, which reports its failure.
- ``threads``: in this process; the runs of a chunk integrate side by side in CasADi's thread map
  (``Function.map(n, "thread", workers)``). A Python thread pool does not help:
  CasADi's buffer calls hold the GIL, and its DM calls release it but are not safe
  when two threads use one integrator. Initialisation and result evaluation stay
  serial Python, which bounds the speed-up. Closed-loop scenario runs go one
  after another (only their native C loop releases the GIL; the initial point
  and the results are Python): run them in parallel with processes or Dask.
- ``processes``: a spawned process pool; each process receives the compiled model once (pickled)
  and caches it with its integrators. A worker that dies (a crash, out of
  memory) costs only its own chunk: the pool is restarted for the others. A
  script starts such a sweep under ``if __name__ == "__main__":``.
- ``dask``: ``dask.distributed``: a LocalCluster of ``workers`` processes, or the scheduler at
  ``scheduler`` ("tcp://host:port": a cluster of ``dask worker`` processes on
  any machines, sized by the worker threads it has; docs/cluster.md). Each
  worker unpickles the model once and keeps it with its closed loop for later
  sweeps; the runs of a worker that dies are retried on another by Dask, then
  recorded as failed, and a resume computes them.

An existing ``concurrent.futures`` executor or ``distributed.Client`` may be given as
``executor`` to reuse warm workers.

A run that fails (solver, initialisation) is recorded with ``status`` "failed", its error
message and its partial data (NaN after the failure); the others go on.

Storage: with ``out=DIR`` each finished chunk of runs is written at once to
``DIR/chunks/runs-FIRST-LAST.nc`` (netCDF-4, trajectories compressed losslessly with
blosc-lz4, zlib where the netCDF library lacks it; a temporary file renamed into place, so a
chunk is complete or absent) and dropped: the caller never holds more than one chunk of
trajectories, and the chunk files are the only copy (no second ``sweep.nc``). The result is
the store opened lazily (Dask arrays, one block per chunk); :func:`open_sweep` opens it later.
Called again with the same arguments, the sweep reads which runs the store holds (their run,
swept values and status, not their trajectories) and computes only the others. Without
``out`` the runs are held in memory. Why netCDF per chunk rather than Zarr: docs/sweeps.md.

What is kept (``keep=``, ``--keep``): "outputs" (default), "all" (every variable) or
"metrics" (scalars per run: status, error, the swept values, the scenario's or the user's
metrics, or for a plant sweep with neither each output's ``_final``, ``_min`` and ``_max``;
computed where the run ran, so only scalars travel back); ``keep_every=K`` keeps
``time[::K]``.

The package: :mod:`~hydroflex.sweep.settings` (the bottom module: option names, ``Settings``,
``RunResult``, ``Keep``), :mod:`~hydroflex.sweep.runs` (one chunk of runs),
:mod:`~hydroflex.sweep.store` (the fingerprint, the chunk store ``out/``, the chunk Datasets,
:func:`open_sweep`), :mod:`~hydroflex.sweep.executors`, :mod:`~hydroflex.sweep.api`
(:func:`sweep`), :mod:`~hydroflex.sweep.cluster` (a scheduler and workers started as separate
processes, for tests and benchmarks), :mod:`~hydroflex.sweep.designs` and
:mod:`~hydroflex.sweep.sensitivity` (sampled designs, Sobol' indices). The closed-loop scenario
runs live in :mod:`hydroflex.experiments.closed_loop`, the command line in :mod:`hydroflex.cli`,
the benchmarks in :mod:`hydroflex.bench.sweeps`.
"""
from .api import resolve_model, sweep
from .designs import (DESIGNS, Design, ParameterRange, latin_hypercube, make_design,
                      saltelli_design, sobol_design)
from .runs import run_chunk
from .settings import (EXECUTORS, KEEP, SCENARIO_KEYS, SIMULATE_OPTIONS, Keep, RunResult,
                       Settings)
from .sensitivity import sobol_indices
from .store import Results, Store, chunk_dataset, fingerprint, open_sweep

__all__ = ["sweep", "open_sweep", "resolve_model", "run_chunk", "RunResult", "Settings", "Keep",
           "Results", "Store", "chunk_dataset", "fingerprint", "EXECUTORS", "SIMULATE_OPTIONS",
           "SCENARIO_KEYS", "KEEP"]
__all__ += ["Design", "ParameterRange", "DESIGNS", "latin_hypercube", "sobol_design",
            "saltelli_design", "make_design", "sobol_indices"]
