"""Where hydroflex keeps what it builds once (compiled C libraries, compiled models), and how an
entry is written and trusted.

``HYDROFLEX_CACHE`` moves it; the default is ``$XDG_CACHE_HOME/hydroflex`` or
``~/.cache/hydroflex``.  A bottom module: it imports nothing of hydroflex.

Every entry carries its content hash: ``NAME`` and beside it ``NAME.sha256`` (the sha256 of
the entry's bytes), each written to a temporary file and renamed, the hash after the entry.
A reader checks the hash *before* it unpickles or loads anything (:func:`read_verified`,
:func:`verified`); an entry whose hash is missing or differs, or that fails to load, is set
aside as ``NAME.bad-<unix time>`` (:func:`set_aside`, with a one-line warning) and rebuilt.
A cache that cannot be used (``HYDROFLEX_CACHE`` a file, a read-only or full file system):
:func:`usable` returns None and the caller works without it (one line of notice per process).
Two processes writing one entry at once: a reader that comes between an entry's rename and its
hash's finds no hash and rebuilds (a needless warning, never an unverified load).
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import time
import warnings
from pathlib import Path

__all__ = ["cache_dir", "usable", "verified", "read_verified", "publish", "set_aside",
           "sidecar", "CacheWarning"]

_NOTICED: set = set()
_USABLE: set = set()


class CacheWarning(RuntimeWarning):
    """A cache entry was damaged (set aside and rebuilt) or the cache cannot be used."""


def cache_dir() -> Path:
    """The cache directory (not created here)."""
    root = os.environ.get("HYDROFLEX_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "hydroflex"


def _reason(err: OSError) -> str:
    return err.strerror or str(err) or type(err).__name__


def _warn_once(message: str) -> None:
    """One notice per process and cache directory that it cannot be used or written."""
    key = str(cache_dir())
    if key not in _NOTICED:
        _NOTICED.add(key)
        warnings.warn(message, CacheWarning, stacklevel=3)


def usable(sub: str) -> Path | None:
    """``cache_dir()/sub``, created, if a file can be written in it; else None (the caller
    then runs without the cache) after one warning per process naming the directory."""
    folder = cache_dir() / sub
    if folder in _USABLE:                   # checked once per process (a write that fails
        return folder                       # later is handled by publish)
    probe = folder / f".probe-{secrets.token_hex(4)}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with open(probe, "xb", buffering=0) as f:
            f.write(b"0" * 512)             # a full disk refuses data, not always a name
    except OSError as err:
        _warn_once(f"the cache {folder} cannot be used ({_reason(err)}); "
                   "running without it (HYDROFLEX_CACHE moves it)")
        return None
    finally:
        with contextlib.suppress(OSError):
            probe.unlink()
    _USABLE.add(folder)
    return folder


def sidecar(path: Path) -> Path:
    """The hash file of the entry ``path``: ``path`` + ``.sha256``."""
    path = Path(path)
    return path.with_name(path.name + ".sha256")


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _check(path: Path) -> tuple[bytes | None, str]:
    """(the entry's bytes, "") when its hash matches; (None, "") when there is no entry;
    (None, why) when it is damaged."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return None, ""
    except OSError as err:
        return None, f"unreadable ({_reason(err)})"
    try:
        want = sidecar(path).read_text().split()[0]
    except (OSError, IndexError, UnicodeDecodeError):
        return None, "its content hash is missing"
    if _digest(data) != want:
        return None, "its content hash does not match"
    return data, ""


def read_verified(path: Path) -> bytes | None:
    """The bytes of the entry ``path`` if its hash matches, else None (a damaged entry is set
    aside first, with its warning). Unpickle these bytes, never the file again."""
    data, why = _check(path)
    if why:
        set_aside(path, why)
    return data


def verified(path: Path) -> bool:
    """True if the entry ``path`` exists and its hash matches (load it by this path); a
    damaged entry is set aside (with its warning) and False returned."""
    return read_verified(path) is not None


def set_aside(path: Path, why: str) -> None:
    """Rename the damaged entry ``path`` to ``path.bad-<unix time>`` (an earlier set-aside
    copy of it is deleted), drop its hash file, and warn in one line that it is rebuilt."""
    path = Path(path)
    with contextlib.suppress(OSError):
        for old in path.parent.glob(path.name + ".bad-*"):
            old.unlink()
    try:
        os.replace(path, path.with_name(f"{path.name}.bad-{int(time.time())}"))
    except FileNotFoundError:
        pass
    except OSError:
        with contextlib.suppress(OSError):
            path.unlink()
    with contextlib.suppress(OSError):
        sidecar(path).unlink()
    warnings.warn(f"the cache entry {path} is damaged ({why}); set aside and "
                  "rebuilt", CacheWarning, stacklevel=3)


def _replace_with(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def publish(path: Path, data: bytes) -> bool:
    """Write the entry ``path`` with ``data``, then its hash file, each through a temporary
    file and a rename. False (after one warning per process) where it cannot be written:
    the run goes on without it."""
    path = Path(path)
    written = False
    try:
        _replace_with(path, data)
        written = True
        _replace_with(sidecar(path), f"{_digest(data)}  {path.name}\n".encode())
        return True
    except OSError as err:
        if written:                         # an entry without its hash: nobody may trust it
            for p in (path, sidecar(path)):
                with contextlib.suppress(OSError):
                    p.unlink()
        _warn_once(f"could not write {path.name} to the cache {path.parent} "
                   f"({_reason(err)}); it is built again next time")
        return False
