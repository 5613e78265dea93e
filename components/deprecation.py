"""Old names kept importable for one release, each with a DeprecationWarning naming the new one.

A module that renamed something defines ``__getattr__ = deprecated_names(__name__, {...})``
(PEP 562): the old name still resolves, to the very same object, and warns once per use site.
"""
from __future__ import annotations

import warnings

__all__ = ["REMOVAL", "deprecated_names"]

REMOVAL = "0.3"
"""The release that drops the old names (they were renamed in 0.2)."""


def deprecated_names(module: str, renamed: dict):
    """A module ``__getattr__`` resolving each old name of ``renamed`` ({old: (new dotted name,
    loader)}, the loader a function returning the object) with a DeprecationWarning."""

    def __getattr__(name):
        if name not in renamed:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new, load = renamed[name]
        warnings.warn(f"{module}.{name} is deprecated and goes in hydroflex {REMOVAL}; use "
                      f"{new}", DeprecationWarning, stacklevel=2)
        return load()

    return __getattr__
