"""Where hydroflex keeps what it builds once: compiled C libraries, compiled models.

``HYDROFLEX_CACHE`` moves it; the default is ``$XDG_CACHE_HOME/hydroflex`` or
``~/.cache/hydroflex``.  A bottom module: it imports nothing of hydroflex.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir() -> Path:
    """The cache directory (not created here)."""
    root = os.environ.get("HYDROFLEX_CACHE")
    if root:
        return Path(root)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "hydroflex"
