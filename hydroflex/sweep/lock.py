"""One sweep per store: :class:`StoreLock`, an advisory lock (``fcntl.flock``) on ``out/sweep.lock``
that records the holder's pid and host.

The kernel drops a flock when its holder exits, however it exits (kill -9 included), so a lock
left by a dead process is free to take: its file still names the dead process and is simply
taken over (the new holder writes its own pid). A clean release removes the file while it is
still locked; a process that opened the file just before that finds, once it holds the lock,
that the path no longer names the file it locked, and tries again (the usual flock-and-unlink
pattern), so two holders can never hold two different files.

The lock is advisory: it keeps hydroflex sweeps apart, not other programs; on a file system
without flock (some network file systems) the sweep goes on unlocked after a one-line warning.
"""
from __future__ import annotations

import errno
import os
import socket
import warnings
from pathlib import Path

from ..core import ModelError

try:
    import fcntl
except ImportError:         # not a POSIX system: no flock, the sweep goes on unlocked
    fcntl = None

LOCK_NAME = "sweep.lock"


def holder(path) -> str:
    """Who a lock file names: "pid N on HOST" (or what it holds, if it is not that)."""
    try:
        text = Path(path).read_text(errors="replace")[:200].split()
    except OSError:
        return "an unknown process"
    if len(text) == 2 and text[0].isdigit():
        return f"pid {text[0]} on {text[1]}"
    return "an unknown process"


class StoreLock:
    """The advisory lock of the store directory ``out`` (``out/sweep.lock``), taken at once or
    refused with a ModelError naming the directory and the process holding it. A context
    manager; :meth:`release` (also on exit) unlocks and removes the file."""

    def __init__(self, out):
        self.dir = Path(out)
        self.path = self.dir / LOCK_NAME
        self.fd = None
        if fcntl is None:
            warnings.warn(f"sweep: {self.dir} cannot be locked on this system (no fcntl); make "
                          "sure no other sweep writes there at the same time", RuntimeWarning,
                          stacklevel=3)
            return
        for _ in range(100):        # the path re-created by a releasing holder: try again
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as err:
                raise ModelError(f"out {self.dir}: cannot create the lock {self.path} "
                                 f"({err.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise ModelError(f"out {self.dir} is in use by another sweep ({holder(self.path)}"
                                 f", lock {self.path}); wait for it to end or give another out "
                                 "directory") from None
            except OSError as err:
                os.close(fd)
                if err.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    raise
                warnings.warn(f"sweep: {self.dir} cannot be locked ({err.strerror}); make sure "
                              "no other sweep writes there at the same time", RuntimeWarning,
                              stacklevel=3)
                return
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:            # released and removed between our open and our lock
                os.close(fd)
                continue
            self.fd = fd
            os.ftruncate(fd, 0)     # a dead holder's pid is overwritten: taken over
            os.pwrite(fd, f"{os.getpid()} {socket.gethostname()}\n".encode(), 0)
            return
        raise ModelError(f"out {self.dir}: could not take the lock {self.path}")

    def release(self):
        """Remove the lock file and unlock (idempotent)."""
        if self.fd is None:
            return
        try:
            os.unlink(self.path)
        except OSError:
            pass
        os.close(self.fd)           # closing the last descriptor drops the flock
        self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def __del__(self):
        try:
            self.release()
        except Exception:           # noqa: BLE001 - at interpreter exit os may be gone
            pass
