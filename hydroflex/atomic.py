"""Result files that are complete or absent, and output paths checked before the work starts.

::

    check_output("out/run.csv", "--out")         # before the simulation: one-line ModelError
    with atomic_write("out/run.csv") as tmp:     # after it: write tmp, then rename into place
        frame.to_csv(tmp)

``atomic_write`` gives a temporary name in the same directory (same file system, so the rename
is atomic; same suffix, so writers that choose the format by the suffix still do); when the
block ends the file is flushed to disk and ``os.replace``\\ d over ``path``. If the block fails
(a full disk, a writer error) the temporary file is removed and an earlier file at ``path``
is left as it was, the way SQLite never loses a committed write.

Nothing left behind: every temporary file or directory hydroflex makes lives in a context
manager (``atomic_write``, ``tempfile.TemporaryDirectory``) that removes it when the block
ends, also on Ctrl-C (KeyboardInterrupt). :func:`exit_on_sigterm` (the CLI calls it) makes
SIGTERM raise :class:`Terminated`, a KeyboardInterrupt, so a terminated run cleans up the
same way instead of dying with its temporary files in place.
"""
from __future__ import annotations

import contextlib
import os
import secrets
import signal
import threading
from pathlib import Path

from .core import ModelError


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (:func:`exit_on_sigterm`): unwinds like Ctrl-C, so every ``finally``
    and context manager removes its temporary files."""


def _terminate(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # a second SIGTERM ends the process at once
    raise Terminated(f"terminated by signal {signum}")


def exit_on_sigterm() -> bool:
    """Make SIGTERM raise :class:`Terminated` in the main thread (once; the next SIGTERM kills
    as usual). False where it cannot be installed (not the main thread) or SIGTERM is
    ignored."""
    if threading.current_thread() is not threading.main_thread() or \
            signal.getsignal(signal.SIGTERM) is signal.SIG_IGN:
        return False
    signal.signal(signal.SIGTERM, _terminate)
    return True


class WriteError(OSError):
    """Writing a result failed (e.g. the disk is full); an earlier file at the path is kept.
    ``errno`` is the cause's; the message names the path."""

    def __str__(self):
        return str(self.strerror)


def _reason(err) -> str:
    text = getattr(err, "strerror", None) or str(err) or type(err).__name__
    return " ".join(str(text).split())


def _fsync(path, directory=False):
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path):
    """Context manager: yields a temporary path beside ``path``; on success it is renamed to
    ``path``. A failure of the block (OSError, or a writer's RuntimeError such as netCDF's
    HDF error) removes the temporary file and raises :class:`WriteError` naming ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(err, (OSError, RuntimeError)) and not isinstance(err, WriteError):
            kept = "; the earlier file is unchanged" if path.exists() else ""
            raise WriteError(getattr(err, "errno", None) or 0,
                             f"cannot write {path}: {_reason(err)}{kept}", str(path)) from err
        raise
    with contextlib.suppress(OSError):      # make the rename itself durable
        _fsync(path.parent, directory=True)


def check_output(path, option="--out", *, directory=False, suffixes=None) -> Path:
    """Check before any work that ``path`` can be written: a file (its directory is created
    if missing and must take a new file) or, with ``directory``, a directory (created if
    missing). ``suffixes``: the allowed file name endings. Raises a one-line ModelError
    naming ``option`` and the path; returns the path."""
    path = Path(path)
    where = f"{option} {path}"
    if suffixes is not None and not directory and path.suffix not in suffixes:
        raise ModelError(f"{where}: the file name must end in {' or '.join(suffixes)}")
    if directory and path.exists() and not path.is_dir():
        raise ModelError(f"{where}: is an existing file, not a directory")
    if not directory and path.is_dir():
        raise ModelError(f"{where}: is a directory; give a file name")
    folder = path if directory else path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ModelError(f"{where}: cannot create the directory {err.filename or folder} "
                         f"({_reason(err)})") from None
    probe = folder / f".hydroflex-probe-{secrets.token_hex(4)}"
    try:
        with open(probe, "xb"):
            pass
    except OSError as err:
        raise ModelError(f"{where}: cannot write in {folder} ({_reason(err)})") from None
    with contextlib.suppress(OSError):
        probe.unlink()
    return path
