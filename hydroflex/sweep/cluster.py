"""A Dask cluster started the way a cluster is started: ``dask scheduler`` and ``dask worker
tcp://...`` as separate processes, here all on this machine (:class:`ProcessCluster`, for the
tests and the benchmarks). A sweep reaches it by its address, as it reaches a cluster of many
machines: ``sweep(..., executor="dask", scheduler=cluster.address)``.

On a real cluster the same two commands run on its nodes, or dask-jobqueue / dask-kubernetes
start them (docs/cluster.md)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..core import ModelError


def dask_command() -> list[str]:
    """The ``dask`` command of this Python (its own bin directory, else ``python -m dask``)."""
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


class ProcessCluster:
    """A scheduler and ``workers`` worker processes on 127.0.0.1, each its own ``dask``
    command (a nanny and its worker, ``--nthreads 1``), in a scratch directory that is removed
    on :meth:`close`. ``scheduler_env``: environment variables of the scheduler only (e.g.
    ``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES``). The processes are started in their own
    process groups, and :meth:`close` ends every one of them (terminate, then kill), also when
    the caller failed; a scheduler or worker left by a killed caller exits on its own (the
    scheduler after ``idle_timeout`` s without work, a worker ``death_timeout`` s after its
    scheduler is gone).

        with ProcessCluster(2) as cluster:
            ds = sweep("rig", grid=..., executor="dask", scheduler=cluster.address)
    """

    def __init__(self, workers=2, memory_limit="2GB", timeout=180.0, scheduler_env=None,
                 idle_timeout=600, death_timeout=60):
        self.timeout = float(timeout)
        self.dir = Path(tempfile.mkdtemp(prefix="hydroflex-dask-"))
        self.procs: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        try:
            info = self.dir / "scheduler.json"
            self.scheduler = self._start(
                ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                 "--scheduler-file", str(info), "--idle-timeout", str(idle_timeout)],
                "scheduler", {**os.environ, **(scheduler_env or {})})
            self.address = self._address(info)
            for k in range(int(workers)):
                self.workers.append(self._start(
                    ["worker", self.address, "--nthreads", "1", "--nworkers", "1",
                     "--memory-limit", str(memory_limit), "--host", "127.0.0.1",
                     "--no-dashboard", "--death-timeout", str(death_timeout),
                     "--local-directory", str(self.dir / f"worker-{k}"),
                     "--name", f"worker-{k}"], f"worker-{k}", os.environ))
            self.wait_for_workers(int(workers))
        except BaseException:
            self.close()
            raise

    def _start(self, args, name, env):
        log = open(self.dir / f"{name}.log", "w")
        try:
            proc = subprocess.Popen(dask_command() + args, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=env, cwd=self.dir,
                                    start_new_session=True)
        finally:
            log.close()
        self.procs.append(proc)
        return proc

    def log(self, name="scheduler") -> str:
        """The output of the scheduler or of ``worker-<k>`` so far."""
        path = self.dir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def _address(self, info):
        end = time.monotonic() + self.timeout
        while time.monotonic() < end:
            if self.scheduler.poll() is not None:
                raise ModelError(f"dask scheduler exited ({self.scheduler.returncode}): "
                                 + self.log()[-2000:])
            try:
                return json.loads(info.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        raise ModelError(f"dask scheduler: no address after {self.timeout:g} s")

    def client(self, **kw):
        """A ``distributed.Client`` of this cluster."""
        from distributed import Client
        return Client(self.address, timeout=self.timeout, **kw)

    def wait_for_workers(self, n):
        """Block until ``n`` workers are connected (ModelError after ``timeout`` s)."""
        with self.client() as client:
            try:
                client.wait_for_workers(n, timeout=self.timeout)
            except TimeoutError:
                dead = [p.args[1] for p in self.workers if p.poll() is not None]
                raise ModelError(f"dask cluster: {n} workers not connected after "
                                 f"{self.timeout:g} s (exited: {dead}); "
                                 + self.log("worker-0")[-2000:]) from None

    def worker_pids(self) -> dict:
        """{worker address: pid of its worker process} (the nannies' children)."""
        with self.client() as client:
            return client.run(os.getpid)

    def close(self):
        """End every process this cluster started (its process groups), remove its files."""
        for proc in reversed(self.procs):       # workers first, the scheduler last
            if proc.poll() is None:
                _signal_group(proc, signal.SIGTERM)
        end = time.monotonic() + 20.0
        for proc in self.procs:
            try:
                proc.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            _signal_group(proc, signal.SIGKILL)    # what is left of its group
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                pass
        self.procs = []
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _signal_group(proc, sig):
    """Signal the process group of ``proc`` (started with start_new_session: its pid is the
    group id), so that a nanny's worker process goes with it."""
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
