"""Shipped models compiled once: per process, and on disk across processes.

``compiled_model("loader-prop")`` compiles the shipped model the first time and keeps it: in
this process (a dict), and as a pickle in ``cache_dir()/models`` keyed by a hash of the
hydroflex and component-library sources, the hydroflex, CasADi and Python versions and the
model's name, so another process (``hydroflex simulate loader-prop``) loads it instead of
compiling.  Entries carry their sha256 (:mod:`hydroflex.cachedir`): it is checked before the
pickle is read, and an entry that is damaged (a flipped byte, truncated, no hash) or cannot be
read (another CasADi) is set aside with a one-line warning and rebuilt.  A cache that cannot
be written (a file, read-only, full) means compiling in memory.
``HYDROFLEX_MODEL_CACHE=0`` turns the disk cache off.

Pruning: every source change (an edit, an upgrade of hydroflex or CasADi) gives each model a
new entry (about 1.2 MB for a loader).  After writing one, :func:`prune` deletes the entries
of other versions: per model it keeps the current entry and the newest ``KEEP - 1`` others
(``HYDROFLEX_MODEL_CACHE_KEEP``, default 3 in all: switching between two branches does not
compile each time) that are younger than ``MAX_AGE_DAYS`` (30).

The entry also carries the model's own initial point at its default parameters and inputs
(the loaders' static equilibrium, solved once at compile time): a run from the cache with
those values starts without solving it (and without importing scipy).  A start that warns or
fails is not stored, so such a run solves and warns as ever.

A model's parameters stay CasADi parameters, so one compiled model serves every parameter
set (``simulate("loader-prop", params={...})``).  To change its structure or start values,
build the System (``load_model(name)``) and compile that.

A model reference (``"path/machine.py:build"``, ``"package.module:build"``,
:mod:`hydroflex.models`) is cached the same way under a key that adds the referenced file's
content and the function name (:func:`hydroflex.models.reference_digest`): editing the file
compiles it again (the key covers that one file, not other files of yours it imports).
``model.stats["reference"]`` holds the reference and its digest.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import pickle
import sys
import time as _time
import warnings
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

from .cachedir import cache_dir, publish, read_verified, set_aside, sidecar, usable
from .compile import CompiledModel, check_linear_blocks, compile_model
from .core import Component, ModelError
from .initialize import initial_point
from .models import MODELS, load_model, parse_reference, reference_digest

__all__ = ["compiled_model", "source_hash", "cache_path", "clear_memory", "prune", "KEEP",
           "MAX_AGE_DAYS"]

KEEP = 3
"""Entries kept per model across source versions, the current one included."""
MAX_AGE_DAYS = 30.0
"""Entries of other versions older than this are deleted."""

_MEMORY: dict[tuple, CompiledModel] = {}
_IN_USE: set[tuple[str, str]] = set()
_SOURCE_HASH: list[str] = []


def _package_dirs() -> list[Path]:
    """hydroflex's own directory and the component library's (installed as
    hydroflex.components from its own directory)."""
    library = importlib.util.find_spec("hydroflex.components")
    return [Path(__file__).resolve().parent, Path(library.origin).resolve().parent]


def source_hash() -> str:
    """sha256 over every Python source of hydroflex (``__init__.py`` carries its version) and
    its component library, and the CasADi and Python versions; computed once per process."""
    if not _SOURCE_HASH:
        h = hashlib.sha256()
        h.update(f"casadi {ca.CasadiMeta.version()}; "
                 f"python {sys.version_info[:2]}".encode())
        for root in _package_dirs():
            for path in sorted(root.rglob("*.py")):
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
        _SOURCE_HASH.append(h.hexdigest())
    return _SOURCE_HASH[0]


def entry_key(name: str) -> str:
    """What an entry of ``name`` must carry: :func:`source_hash`, and for a model reference
    also its :func:`~hydroflex.models.reference_digest` (the file's content)."""
    if parse_reference(name) is None:
        return source_hash()
    return hashlib.sha256(f"{source_hash()} {reference_digest(name)}".encode()).hexdigest()


def _entry_name(name: str) -> str:
    """A file-name-safe stem for ``name`` (a reference: ``ref`` and a hash of its text)."""
    ref = parse_reference(name)
    return name if ref is None else "ref" + hashlib.sha256(ref.text.encode()).hexdigest()[:16]


def cache_path(name: str, linear_blocks: str = "auto", folder: Path | None = None) -> Path:
    """The disk cache entry of the shipped model or model reference ``name`` compiled with
    ``linear_blocks`` (an "auto" entry is its own: what auto resolves to is decided by the
    sources the key hashes), in ``folder`` (default ``cache_dir()/models``)."""
    folder = cache_dir() / "models" if folder is None else folder
    stem = f"{_entry_name(name)}-{linear_blocks}-{entry_key(name)[:24]}"
    return folder / f"{stem}.pkl"


def _disk_enabled() -> bool:
    return os.environ.get("HYDROFLEX_MODEL_CACHE", "1") not in ("0", "off", "no", "")


def _read(path: Path, name: str, linear_blocks: str) -> CompiledModel | None:
    """The cached model at ``path``, or None. Its bytes are checked against their hash
    (:func:`~hydroflex.cachedir.read_verified`) before anything is unpickled; an entry that
    then fails to unpickle, or is another model's, is set aside and rebuilt."""
    blob = read_verified(path)
    if blob is None:
        return None
    try:
        with ca.global_unpickle_context():
            entry = pickle.loads(blob)
        if entry.get("key") != entry_key(name) or entry.get("name") != name or \
                entry.get("linear_blocks") != linear_blocks:
            raise ValueError(f"it holds another entry than {name!r}")
        model = entry["model"]
        if not isinstance(model, CompiledModel):
            raise TypeError(f"it holds a {type(model).__name__}")
        return model
    except Exception as err:                # noqa: BLE001 - a verified entry of another CasADi
        set_aside(path, f"it does not load: {' '.join(str(err).split())[:120]}")
        return None


def own_start(model: CompiledModel) -> dict:
    """``{"initial_points": memo}`` with the model's own initial point at its default
    parameters and input start values (what a run with none given asks for), or {} if that
    start warns or fails (the run then solves it and says so itself)."""
    u0 = np.array([fv.start for fv in model.inputs], float)
    memo = model.cache.setdefault("initial_points", {})
    before = set(memo)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            initial_point(model, model.param_values(), u0, 0.0)
        except Exception:                   # noqa: BLE001 - the run reports it
            return {}
    if caught:                              # forgotten here too: the run warns itself
        for key in set(memo) - before:
            memo.pop(key)
        return {}
    return {"initial_points": dict(memo)}


def _write(path: Path, name: str, linear_blocks: str, model: CompiledModel):
    """Store the compiled model at ``path`` with its content hash (a cache that cannot be
    written costs speed, not the run: :func:`~hydroflex.cachedir.publish` warns once)."""
    with ca.global_pickle_context():
        blob = pickle.dumps({"key": entry_key(name), "name": name,
                             "linear_blocks": linear_blocks,
                             "model": replace(model, cache=own_start(model))},
                            protocol=pickle.HIGHEST_PROTOCOL)
    publish(path, blob)


def _keep() -> int:
    text = os.environ.get("HYDROFLEX_MODEL_CACHE_KEEP", str(KEEP))
    try:
        return max(1, int(text))
    except ValueError:
        raise ValueError(f"HYDROFLEX_MODEL_CACHE_KEEP={text!r}: expected a whole number of "
                         "entries to keep per model (at least 1)") from None


def prune(keep: int | None = None, max_age_days: float = MAX_AGE_DAYS,
          now: float | None = None) -> list[Path]:
    """Delete the disk-cache entries of other source versions; return the deleted paths.

    Per model name: the current version's entry (:func:`cache_path`) stays; of the others the
    newest ``keep - 1`` (by modification time; ``keep`` defaults to
    ``HYDROFLEX_MODEL_CACHE_KEEP`` or :data:`KEEP`) stay if younger than ``max_age_days``.
    Files that are not entries (no ``NAME-HASH.pkl``) are left alone; a file that cannot be
    deleted (another process, permissions) is skipped."""
    keep = _keep() if keep is None else max(1, int(keep))
    folder = cache_dir() / "models"
    now = _time.time() if now is None else now
    current = source_hash()[:24]
    # the entries this process uses (a model reference's key is not the source hash alone)
    in_use = set()
    for name, lb in _IN_USE:
        try:
            in_use.add(cache_path(name, lb))
        except ModelError:                  # a referenced file removed since: nothing to keep
            pass
    groups: dict[str, list[tuple[float, Path]]] = {}
    try:
        entries = list(folder.glob("*-*.pkl"))
    except OSError:
        return []
    for path in entries:
        name, _, digest = path.stem.rpartition("-")
        if len(digest) != 24 or digest == current or path in in_use:
            continue
        try:
            groups.setdefault(name, []).append((path.stat().st_mtime, path))
        except OSError:
            continue
    removed = []
    for name, items in groups.items():
        items.sort(reverse=True)
        # the current entry takes one of the ``keep`` places whether or not it exists yet
        for k, (mtime, path) in enumerate(items):
            if k < keep - 1 and now - mtime <= max_age_days * 86400:
                continue
            try:
                path.unlink()
                removed.append(path)
            except OSError:
                continue
            with contextlib.suppress(OSError):
                sidecar(path).unlink()
    return removed


def compiled_model(name: str, linear_blocks: str = "auto") -> CompiledModel:
    """The compiled shipped model or model reference ``name`` (``linear_blocks`` as in
    :func:`~hydroflex.compile.compile_model`): from this process, from the disk cache, or
    compiled now (and stored in both).  ``model.stats["origin"]`` says which."""
    check_linear_blocks(linear_blocks)
    ref = parse_reference(name)
    if ref is not None:
        name = ref.text                     # one entry however the path is written
    key = (name, linear_blocks) if ref is None else (name, linear_blocks, entry_key(name))
    if key in _MEMORY:
        return _MEMORY[key]
    if ref is None and name not in MODELS:
        load_model(name)                    # the error naming the shipped models
    t0 = _time.perf_counter()
    folder = usable("models") if _disk_enabled() else None
    path = cache_path(name, linear_blocks, folder) if folder else None
    _IN_USE.add((name, linear_blocks))
    model = _read(path, name, linear_blocks) if path else None
    if model is not None:
        model.stats.update(origin="disk cache", load_seconds=_time.perf_counter() - t0)
    else:
        model = compile_model(load_model(name), linear_blocks=linear_blocks)
        model.cache.pop("source", None)     # nobody else holds its System
        if path:
            _write(path, name, linear_blocks, model)
            prune()
        model.stats["origin"] = "compiled"
    if ref is not None:
        model.stats["reference"] = {"reference": name, "digest": reference_digest(name)}
    _MEMORY[key] = model
    return model


def as_compiled_model(model, who: str, linear_blocks: str = "auto") -> CompiledModel:
    """The compiled model of a shipped model name or a model reference (``FILE.py:FUNCTION``,
    ``package.module:FUNCTION``; :func:`compiled_model`: compiled once), a System (compiled
    now, ``linear_blocks`` as in :func:`~hydroflex.compile.compile_model`) or
    a CompiledModel (as it is); ModelError naming ``who`` (the function that needs it) for
    anything else."""
    check_linear_blocks(linear_blocks)         # also where a CompiledModel makes it moot
    if isinstance(model, str):
        model = compiled_model(model, linear_blocks)
    if isinstance(model, Component):
        model = compile_model(model, linear_blocks=linear_blocks)
    if not isinstance(model, CompiledModel):
        raise ModelError(f"{who} needs a System, a CompiledModel, a shipped model name or a "
                         "model reference FILE.py:FUNCTION, not "
                         f"{type(model).__name__}")
    return model


def clear_memory():
    """Forget the models compiled in this process (the disk cache stays)."""
    _MEMORY.clear()
