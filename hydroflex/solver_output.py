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


@contextlib.contextmanager
def captured():
    """``with captured() as out:`` run a solver; ``out.text`` is what it printed to stderr.
    Where no temporary file can be made (a full disk), nothing is captured."""
    out = Captured()
    with _LOCK:
        if _STATE["depth"] == 0:
            try:
                tmp = tempfile.TemporaryFile(mode="w+b")
                _flush()
                saved = os.dup(2)
            except OSError:
                tmp = None
            if tmp is not None:
                os.dup2(tmp.fileno(), 2)
                stream = open(os.dup(tmp.fileno()), "w", encoding="utf-8", errors="replace",
                              buffering=1, closefd=True)
                _STATE.update(tmp=tmp, saved=saved, stream=stream, sys_stderr=sys.stderr)
                sys.stderr = stream
        if "tmp" in _STATE:
            _STATE["depth"] += 1
            _flush()
            out.start = os.lseek(_STATE["tmp"].fileno(), 0, os.SEEK_END)
        else:
            out = None
    try:
        yield out if out is not None else Captured()
    finally:
        if out is not None:
            with _LOCK:
                _flush()
                tmp = _STATE["tmp"]
                end = os.lseek(tmp.fileno(), 0, os.SEEK_END)
                out.text = os.pread(tmp.fileno(), end - out.start, out.start).decode(
                    "utf-8", "replace")
                _STATE["depth"] -= 1
                if _STATE["depth"] == 0:
                    sys.stderr = _STATE.pop("sys_stderr")
                    _STATE.pop("stream").close()
                    saved = _STATE.pop("saved")
                    os.dup2(saved, 2)
                    os.close(saved)
                    _STATE.pop("tmp").close()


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
