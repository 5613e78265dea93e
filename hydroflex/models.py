"""Models by name or by reference: ``load_model("rig")`` returns a fresh shipped System,
``load_model("path/to/machine.py:build")`` or ``load_model("package.module:build")`` the
System a function of yours returns (or a module attribute that is a System).

A reference is ``FILE.py:NAME`` (a Python file, loaded as its own module; its directory is on
``sys.path`` while it loads, so it may import its neighbours) or ``package.module:NAME`` (an
importable module).  :func:`resolve_model` is the one place that turns either into a System;
:func:`reference_digest` is what the compile cache and a sweep's store key on (the file's
content and the name), so editing the file compiles it again and refuses a resumed sweep.
Errors name the file and the function: a missing file, no such name, an exception while
loading or building (with the traceback's last frame), a result that is not a System.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

from .core import Component, ModelError


def rig():
    """Supply -> orifice -> chamber A of a cylinder lifting 500 kg on a spring.

    The test rig of the README's example."""
    from hydroflex.components import (Cylinder, Damper, Fixed, Mass, Orifice, PressureSource,
                                       Spring, Tank)
    from .core import System

    m = System("rig", description="constant-pressure supply feeding a cylinder through an "
                                  "orifice; the piston lifts 500 kg against a spring and damper")
    m.add(supply=PressureSource(p=100e5),
          orifice=Orifice(A=1e-5, Cd=0.7, rho=850.0, dp_t=1e5),
          cylinder=Cylinder(A_a=2e-3, A_b=1e-3, V0_a=1e-4, V_h_a=5e-5, B_o=1.5e9, B_h=5e8,
                            Fs=1500, Fc=1000, vs=0.015, kv=1500, k_tanh=4000, i_str=2,
                            stroke=0.5, start={"x": 0.1, "v": 0.0, "p_a": 30e5}),
          load=Mass(m=500.0, g_s=-9.81),
          spring=Spring(c=1e5, s_rel0=0.1),
          damper=Damper(d=2000.0),
          vent=Tank(),
          ground=Fixed())
    m.connect(m.supply.port, m.orifice.a)
    m.connect(m.orifice.b, m.cylinder.a)
    m.connect(m.cylinder.b, m.vent.port)
    m.connect(m.ground.flange, m.cylinder.flange_a, m.spring.flange_a, m.damper.flange_a)
    m.connect(m.cylinder.flange_b, m.load.flange, m.spring.flange_b, m.damper.flange_b)
    m.output("x", m.cylinder.x, "m", "piston stroke")
    m.output("v", m.cylinder.v, "m/s", "piston velocity")
    m.output("p", m.cylinder.p_a, "Pa", "chamber A pressure")
    m.default_experiment.update(t_end=10.0, dt=1e-3)
    return m


def loader_prop():
    """The thesis's wheel loader: flexible boom, load-sensing pump, proportional valves."""
    from .machines.loader import loader_prop as build
    return build()


def loader_digital():
    """The thesis's wheel loader: flexible boom, pump-motor, digital flow-control units."""
    from .machines.loader import loader_digital as build
    return build()


MODELS = {"rig": rig, "loader-prop": loader_prop, "loader-digital": loader_digital}


def list_models() -> dict[str, str]:
    """{name: one-line description} of the shipped models."""
    return {name: (f.__doc__ or "").strip().splitlines()[0] for name, f in MODELS.items()}


def load_model(name: str):
    """A new instance of the shipped model ``name``, or the System of a model reference
    (``FILE.py:FUNCTION``, ``package.module:FUNCTION``; :func:`resolve_model`)."""
    if isinstance(name, str) and parse_reference(name) is not None:
        return resolve_model(name)
    try:
        return MODELS[name]()
    except (KeyError, TypeError):
        raise ModelError(f"no model {name!r}; shipped models: {sorted(MODELS)}, or a model "
                         "reference FILE.py:FUNCTION or package.module:FUNCTION") from None


_MODULE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")


@dataclass(frozen=True)
class Reference:
    """A parsed reference: ``kind`` "file" (``where``: the absolute path of the .py file) or
    "module" (``where``: the dotted module name), ``name`` the attribute in it."""

    kind: str
    where: str
    name: str

    @property
    def text(self) -> str:
        """The canonical reference (an absolute path for a file): what worker processes and
        stores are given."""
        return f"{self.where}:{self.name}"

    def source_path(self) -> Path | None:
        """The Python file the reference's code is in (None: a module without a file)."""
        if self.kind == "file":
            return Path(self.where)
        try:
            spec = importlib.util.find_spec(self.where)
        except (ImportError, ValueError):
            return None
        return Path(spec.origin) if spec is not None and spec.origin else None


def parse_reference(text) -> Reference | None:
    """The :class:`Reference` of ``FILE.py:NAME`` or ``package.module:NAME``; None for a
    string without ``:`` (a shipped name); ModelError for a malformed one."""
    if not isinstance(text, str) or ":" not in text:
        return None
    where, _, name = text.rpartition(":")
    if not _MODULE.match(name or ""):
        raise ModelError(f"model reference {text!r}: {name!r} after ':' is not a Python name "
                         "(FILE.py:FUNCTION or package.module:FUNCTION)")
    if where.endswith(".py"):
        return Reference("file", str(Path(where).expanduser().resolve()), name)
    if _MODULE.match(where):
        return Reference("module", where, name)
    raise ModelError(f"model reference {text!r}: {where!r} is neither a .py file nor a "
                     "module name (FILE.py:FUNCTION or package.module:FUNCTION)")


def reference_digest(ref) -> str:
    """sha256 over a reference's canonical text and the content of its source file: a new
    value whenever the file is edited."""
    ref = parse_reference(ref) if isinstance(ref, str) else ref
    h = hashlib.sha256(ref.text.encode())
    path = ref.source_path()
    if ref.kind == "file" and not path.is_file():
        raise ModelError(f"{ref.text}: no such file {path}")
    if path is not None and path.is_file():
        h.update(path.read_bytes())
    return h.hexdigest()


def last_frame(err: BaseException) -> str:
    """``file:line in function: code`` of the last frame of an exception's traceback."""
    frames = traceback.extract_tb(err.__traceback__)
    if not frames:
        return ""
    f = frames[-1]
    return f" (at {f.filename}:{f.lineno} in {f.name}: {(f.line or '').strip()})"


_LOADED: dict[str, tuple[str, object]] = {}      # file path -> (content digest, module)


def _load_file(path: Path, text: str):
    """The module of a .py file, executed again when its content has changed."""
    if not path.is_file():
        raise ModelError(f"{text}: no such file {path}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    got = _LOADED.get(str(path))
    if got is not None and got[0] == digest:
        return got[1]
    name = "hydroflex_user_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module              # dataclasses and pickling look their module up
    sys.path.insert(0, str(path.parent))    # its neighbours import while it loads
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        sys.modules.pop(name, None)
        raise ModelError(f"{text}: loading {path.name} raised {type(err).__name__}: {err}"
                         f"{last_frame(err)}") from None
    finally:
        try:
            sys.path.remove(str(path.parent))
        except ValueError:
            pass
    _LOADED[str(path)] = (digest, module)
    return module


def resolve_object(ref, what: str = "model"):
    """The object a reference names (the module loaded or imported), not called."""
    ref = parse_reference(ref) if isinstance(ref, str) else ref
    if ref.kind == "file":
        module = _load_file(Path(ref.where), ref.text)
    else:
        try:
            module = importlib.import_module(ref.where)
        except ImportError as err:
            raise ModelError(f"{ref.text}: cannot import module {ref.where!r} ({err})") from None
        except Exception as err:
            raise ModelError(f"{ref.text}: importing {ref.where} raised {type(err).__name__}: "
                             f"{err}{last_frame(err)}") from None
    try:
        return getattr(module, ref.name)
    except AttributeError:
        names = sorted(k for k, v in vars(module).items()
                       if not k.startswith("_") and (callable(v) or isinstance(v, Component))
                       and getattr(v, "__module__", module.__name__) == module.__name__)
        raise ModelError(f"{ref.text}: {ref.where} has no {what} {ref.name!r}; it defines "
                         f"{names}") from None


def resolve_model(ref):
    """The System of a model reference (``FILE.py:FUNCTION`` or ``package.module:FUNCTION``:
    a function of no arguments returning a System, or a System), a shipped name (a new
    instance) or a System (as it is).  ModelError naming the file and the function for a
    missing file or name, an exception (with its last frame) or a result that is no System."""
    if isinstance(ref, Component):
        return ref
    parsed = parse_reference(ref)
    if parsed is None:
        return load_model(ref)
    return built_object(parsed, Component, "System")


def built_object(ref, cls, what: str):
    """The ``cls`` instance a reference names: the object itself, or what calling it (a
    function of no arguments) returns; ModelError naming the reference and ``what`` for
    anything else, or for an exception while building (with its last frame)."""
    ref = parse_reference(ref) if isinstance(ref, str) else ref
    obj = resolve_object(ref, "function")
    if isinstance(obj, cls):
        return obj
    if not callable(obj):
        raise ModelError(f"{ref.text}: {ref.name} is a {type(obj).__name__}, not a "
                         f"function returning a {what} nor a {what}")
    try:
        built = obj()
    except Exception as err:
        raise ModelError(f"{ref.text}: {ref.name}() raised {type(err).__name__}: {err}"
                         f"{last_frame(err)}") from None
    if not isinstance(built, cls):
        raise ModelError(f"{ref.text}: {ref.name}() returned a {type(built).__name__}, "
                         f"not a {what}")
    return built
