"""CasADi's rules, told in the words of the component that broke them.

A component's ``equations()`` runs on CasADi symbols, so Python's own control flow and math
cannot look at their values: ``if x > 0``, ``max(x, 0)`` ask a symbol for its truth value
(CasADi: "Cannot compute the truth value of a CasADi SXElem symbolic expression"),
``math.sqrt(x)`` asks it for a float (CasADi answers NaN, silently), and numpy functions on
a symbol work today only through a legacy path CasADi warns about (a FutureWarning).
:func:`component_equations` runs ``equations()`` with those three turned into one
:class:`~hydroflex.core.ModelError` that names the component, the source line and the
replacement (``ca.if_else``, ``ca.fmax``, ``ca.sqrt``, :mod:`hydroflex.smooth`).
"""
from __future__ import annotations

import contextlib
import os
import threading
import traceback
import warnings

import casadi as ca
import numpy as np

from ..core import Component, ModelError

__all__ = ["component_equations", "REPLACEMENTS"]

REPLACEMENTS = {
    "max(": "ca.fmax(a, b) (or hydroflex.smooth.smooth_max for a C1 corner)",
    "min(": "ca.fmin(a, b) (or hydroflex.smooth.smooth_min)",
    "abs(": "ca.fabs(x)",
    "if ": "ca.if_else(condition, a, b) (or hydroflex.smooth.smooth_step / cubic_step for a "
           "smooth switch)",
    " and ": "ca.logic_and(a, b) inside ca.if_else",
    " or ": "ca.logic_or(a, b) inside ca.if_else",
    "math.": "the CasADi function of the same name (ca.sqrt, ca.exp, ca.log, ca.sin, ca.tanh, "
             "ca.atan2)",
    "np.": "the CasADi function of the same name (ca.sqrt, ca.fmax, ca.tanh, ca.exp)",
    "numpy.": "the CasADi function of the same name (ca.sqrt, ca.fmax, ca.tanh, ca.exp)",
}
"""What to write instead, by the Python construct found on the offending line."""

_LIBRARY_DIRS = tuple(os.path.dirname(m.__file__) + os.sep for m in (ca, np, contextlib))
_HERE = os.path.abspath(__file__)


class _SymbolUsedAsNumber(TypeError):
    """float() of a CasADi symbol (math.* functions call it)."""


_ORIGINAL_FLOAT = ca.SX.__float__
_LOCK = threading.Lock()
_DEPTH = [0]          # compiles under way (threads of a sweep may compile at once)


def _strict_float(self):
    if self.is_constant():
        return _ORIGINAL_FLOAT(self)
    raise _SymbolUsedAsNumber("float() of a CasADi symbol")


@contextlib.contextmanager
def _strict_symbols():
    """float() of a non-constant SX raises instead of giving NaN (while any compile is under
    way); CasADi's numpy FutureWarning raises."""
    with _LOCK:
        _DEPTH[0] += 1
        ca.SX.__float__ = _strict_float
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=r"(?s).*numpy function was called on a "
                                    r"casadi value", category=FutureWarning)
            yield
    finally:
        with _LOCK:
            _DEPTH[0] -= 1
            if _DEPTH[0] == 0:
                ca.SX.__float__ = _ORIGINAL_FLOAT


def _user_frame(exc):
    """The innermost traceback frame outside CasADi, numpy and this module: the line of the
    component that broke the rule (None if there is none)."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not os.path.abspath(f.filename).startswith(_LIBRARY_DIRS)
              and os.path.abspath(f.filename) != _HERE]
    return frames[-1] if frames else None


def _replacement(line: str, kind: str) -> str:
    found = [fix for key, fix in REPLACEMENTS.items() if key in f" {line}"]
    if found:
        return "; ".join(dict.fromkeys(found))
    return {"truth": REPLACEMENTS["if "] + ", " + REPLACEMENTS["max("],
            "float": REPLACEMENTS["math."],
            "numpy": REPLACEMENTS["np."]}[kind]


def _rule_error(where: str, exc, kind: str) -> ModelError:
    what = {"truth": "Python control flow (if, and/or, max, min) on a CasADi symbol",
            "float": "a Python number function (math.*, float()) on a CasADi symbol (CasADi "
                     "would give NaN)",
            "numpy": "a numpy function on a CasADi symbol"}[kind]
    frame = _user_frame(exc)
    line = (frame.line or "").strip() if frame else ""
    at = f" at {os.path.basename(frame.filename)}:{frame.lineno} `{line}`" if frame else ""
    return ModelError(f"{where}: equations() uses {what}{at}; equations are CasADi symbols, "
                      f"write {_replacement(line, kind)}")


def component_equations(comp: Component, where: str) -> list:
    """The equations ``comp.equations()`` yields, evaluated under CasADi's rules; a broken
    rule is a ModelError naming ``where`` (the component), the line and the replacement."""
    with _strict_symbols():
        try:
            return list(comp.equations())
        except _SymbolUsedAsNumber as exc:
            raise _rule_error(where, exc, "float") from None
        except FutureWarning as exc:
            raise _rule_error(where, exc, "numpy") from None
        except RuntimeError as exc:
            if "truth value of a CasADi" not in str(exc):
                raise
            raise _rule_error(where, exc, "truth") from None
