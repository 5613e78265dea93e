"""What SUNDIALS and CasADi print while a solver runs, caught at the file-descriptor level.

CasADi writes its diagnostics (``Function rig_cvodes ... Input 0 (x0): ...``) through
Python's ``sys.stderr``, SUNDIALS's C error handler and the native engine's C code write to
file descriptor 2 directly.  :func:`captured` points both at a temporary file around a solver
call, so that the lines go into the run's recorded error (:func:`relevant`, attached by the
callers) instead of onto the terminal, even under ``--quiet``.

Nested and concurrent captures share one redirection (a reference count under a lock): each
gets what was written while it was open, which, with several threads integrating at once,
may include another thread's lines.  A bottom module: it imports nothing of hydroflex.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading

__all__ = ["Captured", "captured", "relevant"]

_LOCK = threading.Lock()
_STATE: dict = {"depth": 0}


class Captured:
    """The text written to stderr while a :func:`captured` block ran (``text``, after it)."""

    def __init__(self):
        self.text = ""
        self.start = 0


def _flush():
    for stream in (sys.stderr, sys.__stderr__):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass


def _file():
    """The process's capture file and a text stream on it, made once (None where no
    temporary file can be made, e.g. a full disk: then nothing is captured)."""
    if "file" not in _STATE:
        try:
            tmp = tempfile.TemporaryFile(mode="w+b")
            stream = open(os.dup(tmp.fileno()), "w", encoding="utf-8", errors="replace",
                          buffering=1, closefd=True)
        except OSError:
            tmp = stream = None
        _STATE.update(file=tmp, stream=stream)
    return _STATE["file"]


@contextlib.contextmanager
def captured():
    """``with captured() as out:`` run a solver; ``out.text`` is what it printed to stderr."""
    out = Captured()
    with _LOCK:
        tmp = _file()
        if tmp is not None:
            fd = tmp.fileno()
            if _STATE["depth"] == 0:
                _flush()
                _STATE.update(saved=os.dup(2), sys_stderr=sys.stderr)
                os.dup2(fd, 2)
                sys.stderr = _STATE["stream"]
            _STATE["depth"] += 1
            out.start = os.fstat(fd).st_size      # (fstat: a tenth of an lseek's cost)
    try:
        yield out
    finally:
        if tmp is not None:
            with _LOCK:
                _flush()
                end = os.fstat(fd).st_size
                if end > out.start:
                    out.text = os.pread(fd, end - out.start, out.start).decode("utf-8",
                                                                               "replace")
                _STATE["depth"] -= 1
                if _STATE["depth"] == 0:
                    sys.stderr = _STATE.pop("sys_stderr")
                    saved = _STATE.pop("saved")
                    os.dup2(saved, 2)
                    os.close(saved)
                    if end:                     # the file never grows past one capture
                        os.ftruncate(fd, 0)
                        os.lseek(fd, 0, os.SEEK_SET)


def relevant(text: str, limit: int = 12, width: int = 200) -> list[str]:
    """The captured ``text`` as at most ``limit`` distinct lines of at most ``width``
    characters, in the order they first came, each repeated one with its count (``(x40)``);
    blank lines dropped."""
    counts: dict[str, int] = {}
    for line in text.splitlines():
        line = " ".join(line.split())
        if line:
            counts[line] = counts.get(line, 0) + 1
    out = [(t if len(t) <= width else t[:width - 3] + "...") + (f" (x{n})" if n > 1 else "")
           for t, n in list(counts.items())[:limit]]
    if len(counts) > limit:
        out.append(f"... and {len(counts) - limit} more distinct lines")
    return out
