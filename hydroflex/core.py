"""Declare: variables, parameters, connectors, components and systems.

A component is a Python class whose class attributes declare its parameters (:class:`Param`),
variables (:class:`Var`) and ports (a :class:`Connector` subclass), and whose ``equations()``
yields equations written with ``==``::

    class Spring(Component):
        c = Param(1e5, unit="N/m", min=0, doc="stiffness")
        flange_a = Flange()
        flange_b = Flange()
        def equations(self):
            yield self.flange_b.f == self.c * (self.flange_b.s - self.flange_a.s)
            yield self.flange_a.f + self.flange_b.f == 0

Inside ``equations()`` every declared name is a CasADi SX symbol; ``der(v)`` is the time
derivative of a variable (or of an expression of variables); :data:`time` is model time.
Components know nothing of solvers: compilation lives in :mod:`hydroflex.compile`.
"""
from __future__ import annotations

import inspect
import itertools
import math
import weakref

import casadi as ca

from . import schematic, wiring

__all__ = ["Var", "Param", "Across", "Through", "Signal", "Connector", "Component", "System",
           "der", "time", "ModelError", "parameters_section", "RESERVED_NAMES"]

time = ca.SX.sym("time")
"""Model time [s], shared by every component."""

_counter = itertools.count()
_REGISTRY: "weakref.WeakValueDictionary[str, VarInstance]" = weakref.WeakValueDictionary()


RESERVED_NAMES = ("time", "run", "status", "error", "warning")
"""Names a result uses itself (the time coordinate; a sweep's run dimension and its status,
error and warning variables): no output may take them."""


class ModelError(ValueError):
    """An error in the model as the user wrote it (names the component, port or parameter)."""


def check_number(owner: str, value, lo, hi, infinite: bool = False) -> float:
    """``value`` as a float within [lo, hi]; ModelError naming ``owner`` for anything else,
    NaN, or (unless ``infinite``: a controller's output limit) an infinite value."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{owner}: expected a number, got {value!r}") from None
    if math.isnan(v):
        raise ModelError(f"{owner}: value is NaN")
    if math.isinf(v) and not infinite:
        raise ModelError(f"{owner} = {v:g} is not finite; give a finite number")
    if lo is not None and v < lo:
        raise ModelError(f"{owner} = {v:g} is below its minimum {lo:g}")
    if hi is not None and v > hi:
        raise ModelError(f"{owner} = {v:g} is above its maximum {hi:g}")
    return v


# ----------------------------------------------------------------------------- declarations
class Declaration:
    """Metadata shared by variables and parameters (a class-level descriptor)."""

    kind = "variable"

    def __init__(self, start=0.0, *, unit="1", doc="", min=None, max=None, nominal=None,
                 state_priority=0):
        self.start, self.unit, self.doc = start, unit, doc
        self.min, self.max, self.nominal = min, max, nominal
        self.state_priority = state_priority   # > 0 prefer as state, < 0 avoid
        self.name = None

    def __set_name__(self, owner, name):
        self.name = name

    def replace(self, **changes) -> "Declaration":
        """A copy with some fields changed (``T = Base.T.replace(start=0.03)``: a subclass
        keeps the declaration and changes its default)."""
        fields = dict(start=self.start, unit=self.unit, doc=self.doc, min=self.min,
                      max=self.max, nominal=self.nominal, state_priority=self.state_priority)
        fields.update(changes)
        start = fields.pop("start")
        return type(self)(start, **fields)

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._decls[self.name].sym

    def __set__(self, obj, value):
        obj._decls[self.name].set(value)


class Var(Declaration):
    """A continuous-time unknown: start value [unit], bounds, nominal, description.

    A bound may name a parameter of the same component (``max="stroke"``): the bound is
    then that parameter's value in each run, as Modelica's ``x(max = stroke)``."""


class Param(Declaration):
    """A parameter: a CasADi symbol whose value is chosen at simulate time."""

    kind = "parameter"


class Across(Var):
    """Potential variable of a connector (equal at a connection): p, s, phi, u."""


class Through(Var):
    """Flow variable of a connector (sums to zero at a connection), positive into the component."""


class Signal(Across):
    """Value of a real signal connector."""


class VarInstance:
    """One declared scalar of one component instance."""

    def __init__(self, owner, local: str, decl: Declaration):
        self.owner, self.local, self.decl = owner, local, decl
        self.kind = decl.kind
        self.start = decl.start
        self.start_given = False        # True when the user set the start value explicitly
        self.guess_given = False        # True when the user gave a guess (start, not held)
        self.sym = ca.SX.sym(f"{local}#{next(_counter)}")
        self.der_sym = None
        _REGISTRY[self.sym.name()] = self

    unit = property(lambda self: self.decl.unit)
    doc = property(lambda self: self.decl.doc)
    min = property(lambda self: self._bound(self.decl.min))
    max = property(lambda self: self._bound(self.decl.max))
    min_param = property(lambda self: self._bound_param(self.decl.min))
    max_param = property(lambda self: self._bound_param(self.decl.max))

    def _bound(self, bound):
        """A bound as a number: a parameter's bound is its current value."""
        return self._bound_param_instance(bound).value if isinstance(bound, str) else bound

    def _bound_param_instance(self, name):
        param = self.owner._decls.get(name)
        if param is None or param.kind != "parameter":
            raise ModelError(f"{type(self.owner).__name__}.{self.local}: its bound {name!r} is "
                             "not a parameter of the component")
        return param

    def _bound_param(self, bound):
        """The path of the parameter a bound names (None for a number or no bound)."""
        return self._bound_param_instance(bound).path if isinstance(bound, str) else None

    @property
    def path(self) -> str:
        return f"{self.owner.path}.{self.local}" if self.owner.path else self.local

    def set(self, value, fixed=True):
        """Set the value (parameter) or start value (variable); ``fixed=False``: a guess only."""
        label = self.path if self.owner.path else f"{type(self.owner).__name__}.{self.local}"
        self.start = check_number(label, value, self.min, self.max)
        self.start_given = self.start_given or fixed
        self.guess_given = self.guess_given or not fixed

    @property
    def value(self) -> float:
        return self.start


def derivative_name(path: str) -> str:
    """The name of the time derivative of the variable ``path``: ``der(x)``, then ``der(x,2)``,
    ``der(x,3)`` (the structured naming of FMI and Modelica)."""
    if path.startswith("der(") and path.endswith(")"):
        inner, _, order = path[4:-1].rpartition(",")
        if inner and order.isdigit():
            return f"der({inner},{int(order) + 1})"
        return f"der({path[4:-1]},2)"
    return f"der({path})"


def der(expr):
    """Time derivative of a variable or of an expression of variables (parameters are constant)."""
    expr = ca.SX(expr)
    if expr.is_symbolic() and expr.is_scalar():
        var = _REGISTRY.get(expr.name())
        if var is None or var.kind != "variable":
            raise ModelError(f"der(): {expr} is not a variable (parameters are constant)")
        if var.der_sym is None:
            var.der_sym = ca.SX.sym(f"der({var.local})#{next(_counter)}")
        return var.der_sym
    syms = [s for s in ca.symvar(expr) if s.name() in _REGISTRY]
    if not syms:
        return ca.SX.zeros(expr.shape) if not ca.depends_on(expr, time) else ca.jacobian(expr, time)
    out = ca.jacobian(expr, time) if ca.depends_on(expr, time) else 0
    for s in syms:
        if _REGISTRY[s.name()].kind == "variable":
            out = out + ca.jacobian(expr, s) * der(s)
    return out


# ----------------------------------------------------------------------------- connectors
class Connector:
    """A port type: declare its Across and Through variables as class attributes.

    Used inside a component class, ``a = HydraulicPort(doc="inlet")`` declares a port; on the
    instance, ``self.a.p`` is the pressure symbol.
    """

    domain = "generic"          # ports connect only within one domain
    causality = None            # "input"/"output" for signal connectors

    def __init__(self, doc="", **start):
        self.doc, self.start, self.name = doc, start, None

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, obj, objtype=None):
        if obj is None:
            return self
        return obj._ports[self.name]

    @classmethod
    def declarations(cls):
        out = {}
        for klass in reversed(cls.__mro__):
            for k, v in vars(klass).items():
                if isinstance(v, Var):
                    out[k] = v
        return out


class PortInstance:
    """A port of one component instance: attributes give its variables' symbols."""

    def __init__(self, owner, name: str, connector: Connector):
        self.owner, self.name, self.connector = owner, name, connector
        self.type = type(connector)
        self.vars = {k: VarInstance(owner, f"{name}.{k}", d)
                     for k, d in self.type.declarations().items()}
        for k, v in connector.start.items():
            self.vars[k].set(v)

    def __getattr__(self, item):
        if "vars" not in self.__dict__:      # while unpickling or copying
            raise AttributeError(item)
        try:
            return self.__dict__["vars"][item].sym
        except KeyError:
            raise AttributeError(f"port {self.path} ({self.type.__name__}) has no variable "
                                 f"{item!r}; it has {sorted(self.vars)}") from None

    @property
    def path(self) -> str:
        return f"{self.owner.path}.{self.name}" if self.owner.path else self.name

    def __repr__(self):
        return f"<{self.type.__name__} {self.path}>"


# ----------------------------------------------------------------------------- components
def _fmt(v) -> str:
    return v if isinstance(v, str) else f"{v:g}"


def parameters_section(cls) -> str:
    """The "Parameters" section of a component class's docstring, generated from its
    :class:`Param` declarations (inherited ones included, in declaration order): one line per
    parameter, ``name [unit] = default  description (bounds)``; "" if it declares none."""
    params = {}
    for klass in reversed(cls.__mro__):
        for k, v in vars(klass).items():
            if isinstance(v, Param):
                params[k] = v
    if not params:
        return ""
    lines = ["Parameters", "----------"]
    for k, d in params.items():
        bounds = ", ".join(b for b in (f"min {_fmt(d.min)}" if d.min is not None else "",
                                       f"max {_fmt(d.max)}" if d.max is not None else "") if b)
        lines.append(f"{k} [{d.unit}] = {d.start:g}  {d.doc}" + (f" ({bounds})" if bounds else ""))
    return "\n".join(lines)


class Component:
    """Base of every component and system.

    ``Component(name=None, start={"x": 0.1}, guess={"y": 2.0}, **parameters)``: keyword
    arguments set parameter values (validated against their bounds); ``start`` sets start
    values of variables, which the initialisation then holds fixed; ``guess`` sets start values
    that only guide the initialisation (e.g. which assembly of a linkage).
    """

    def __init_subclass__(cls, **kw):
        """Every component class's docstring ends with its Parameters section, generated from
        its declarations (:func:`parameters_section`), so the two never disagree."""
        super().__init_subclass__(**kw)
        section = parameters_section(cls)
        if section:
            doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")
            cls.__doc__ = f"{doc}\n\n{section}\n" if doc else f"{section}\n"

    def __init__(self, name: str | None = None, *, start: dict | None = None,
                 guess: dict | None = None, **params):
        self.__dict__.update(_decls={}, _ports={}, _children={}, _connections=[], _outputs={},
                             _name=name, _parent=None)
        for klass in reversed(type(self).__mro__):
            for k, v in vars(klass).items():
                if isinstance(v, Declaration) and not isinstance(v, Across | Through):
                    self._decls[k] = VarInstance(self, k, v)
                elif isinstance(v, Connector):
                    self._ports[k] = PortInstance(self, k, v)
        for k, v in params.items():
            self._lookup(k, "parameter").set(v)
        for k, v in (start or {}).items():
            self._lookup(k, "variable").set(v)
        for k, v in (guess or {}).items():
            self._lookup(k, "variable").set(v, fixed=False)

    # -- naming
    @property
    def path(self) -> str:
        if self._parent is None:
            return ""
        return f"{self._parent.path}.{self._name}" if self._parent.path else self._name

    @property
    def name(self) -> str:
        return self._name or type(self).__name__

    def __repr__(self):
        ports = ", ".join(f"{k} ({p.type.domain})" for k, p in self._ports.items())
        names = list(self._children)
        parts = (f"; parts {', '.join(names)}" if len(names) <= 6 else
                 f"; {len(names)} parts {', '.join(names[:4])}, ...") if names else ""
        return (f"<{type(self).__name__} {self.path or self.name}"
                + (f": ports {ports}" if ports else "") + parts + ">")

    def __dir__(self):
        """The attributes plus the ports, parts and declared names (``dir(m.lift)`` shows
        the cylinder's ports)."""
        return sorted(set(super().__dir__()) | set(self._ports) | set(self._children)
                      | set(self._decls))

    def _lookup(self, local: str, kind: str) -> VarInstance:
        head, _, rest = local.partition(".")
        if rest and head in self._ports:
            var = self._ports[head].vars.get(rest)
        else:
            var = self._decls.get(local)
        if var is None or var.kind != kind:
            names = sorted(k for k, d in self._decls.items() if d.kind == kind)
            raise ModelError(f"{type(self).__name__} {self.path or self.name!r} has no {kind} "
                             f"{local!r}; its {kind}s are {names}")
        return var

    def set(self, **params):
        """Set parameter values by local name; returns self."""
        for k, v in params.items():
            self._lookup(k, "parameter").set(v)
        return self

    def set_start(self, fixed=True, **starts):
        """Set start values of variables by local name (held fixed, or guesses); returns self."""
        for k, v in starts.items():
            self._lookup(k, "variable").set(v, fixed=fixed)
        return self

    # -- composition
    def add(self, name: str | None = None, component: "Component | None" = None, **components):
        """Add sub-components: ``add("pump", Pump())`` or ``add(pump=Pump(), valve=Valve())``."""
        if name is not None:
            components = {name: component, **components}
        for key, comp in components.items():
            if not isinstance(comp, Component):
                raise ModelError(f"{self.path or self.name}.add({key}=...): expected a component, "
                                 f"got {type(comp).__name__}")
            if not key.isidentifier():
                raise ModelError(f"{self.path or self.name}: component name {key!r} is not a "
                                 "valid identifier")
            if key in self._children or key in self._decls or key in self._ports:
                raise ModelError(f"{self.path or self.name} already has a member named {key!r}")
            if comp._parent is not None:
                raise ModelError(f"component {key!r} is already part of {comp._parent.name!r}")
            comp._name, comp._parent = key, self
            self._children[key] = comp
        self._invalidate()
        return components[next(iter(components))] if len(components) == 1 else None

    def connect(self, *ports: PortInstance):
        """Connect two or more ports acausally (across variables equal, through variables sum to zero)."""
        if len(ports) < 2:
            raise ModelError(f"{self.path or self.name}.connect() needs at least two ports")
        for p in ports:
            if not isinstance(p, PortInstance):
                raise ModelError(f"{self.path or self.name}.connect(): {p!r} is not a port "
                                 "(did you pass a component or a variable?)")
        for p in ports[1:]:
            if p.type.domain != ports[0].type.domain:
                raise ModelError(f"cannot connect {ports[0].path} ({ports[0].type.__name__}) to "
                                 f"{p.path} ({p.type.__name__}): different connector types")
        self._connections.append(ports)
        self._invalidate()

    def expose(self, name: str, port: PortInstance):
        """Make an inner port reachable as a port of this (sub)system under ``name``."""
        self._ports[name] = port
        self._invalidate()
        return port

    def output(self, name: str, expr, unit: str = "1", doc: str = ""):
        """Declare a named output: a signal the user cares about (and the FMU exposes).
        The names the results use themselves (:data:`RESERVED_NAMES`) are refused."""
        where = self.path or self.name
        if not isinstance(name, str) or not name:
            raise ModelError(f"{where}: an output name must be a non-empty string, not {name!r}")
        if name in RESERVED_NAMES:
            raise ModelError(f"{where}: output {name!r} would clash with the results' own "
                             f"{name!r}; reserved names: {', '.join(RESERVED_NAMES)}")
        if name in self._outputs:
            raise ModelError(f"{self.path or self.name}: output {name!r} declared twice")
        self._outputs[name] = (ca.SX(expr), unit, doc)
        self._invalidate()

    def equations(self):
        """Yield this component's own equations as ``lhs == rhs``; none by default."""
        return iter(())

    def steady_hints(self) -> dict:
        """What this component tells a steady start (``init="steady"``) about its operating
        point: ``{variable: (variables it decides)}``, local names.  When the plain steady
        solve fails or lands on a suspicious point (a chamber at its floor, a value the guess
        chose far from it) and the user guessed none of the decided variables, the start is
        solved again with each such variable held at its start value or guess, which gives
        the decided ones (a cylinder: its stroke held where the user put it, the chamber
        pressures that hold the load there, F/A), and then released.  None by default."""
        return {}

    def _invalidate(self):
        """A structural change: drop the compiled model of this component and its parents and
        count the change (a compiled model remembers the count it was compiled at)."""
        node = self
        while node is not None:
            node.__dict__.pop("_compiled", None)
            node.__dict__["_generation"] = node.__dict__.get("_generation", 0) + 1
            node = node._parent

    @property
    def generation(self) -> int:
        """How many structural changes (add, connect, expose, output) this component and its
        parts have seen; with :meth:`declared` values, what a compiled model is keyed by."""
        return self.__dict__.get("_generation", 0)

    def declared(self):
        """Every declared scalar below this component (parameters, variables, port variables),
        depth first: :class:`VarInstance` objects whose ``start`` the user may change."""
        for comp in self.walk():
            yield from comp._decls.values()
            for port in comp._ports.values():
                if port.owner is comp:
                    yield from port.vars.values()

    def __getattr__(self, item):
        children = self.__dict__.get("_children", {})
        if item in children:
            return children[item]
        ports = self.__dict__.get("_ports", {})
        if item in ports:                   # ports exposed from inner components
            return ports[item]
        raise AttributeError(f"{type(self).__name__} {self.__dict__.get('_name') or ''!r} has "
                             f"no attribute {item!r}")

    def __setattr__(self, key, value):
        decl = getattr(type(self), key, None)
        if isinstance(decl, Declaration):
            decl.__set__(self, value)
        elif key.startswith("_") or key in self.__dict__:
            self.__dict__[key] = value
        else:
            raise ModelError(f"{type(self).__name__} {self.path or self.name!r} has no parameter "
                             f"{key!r}")

    # -- walking
    def walk(self):
        """This component and all sub-components, depth first."""
        yield self
        for child in self._children.values():
            yield from child.walk()

    def find(self, path: str) -> VarInstance:
        """The parameter or variable at a dotted path below this component."""
        node, parts = self, path.split(".")
        while parts and parts[0] in node._children:
            node = node._children[parts.pop(0)]
        local = ".".join(parts)
        var = node._decls.get(local)
        if var is None and len(parts) == 2 and parts[0] in node._ports:
            var = node._ports[parts[0]].vars.get(parts[1])
        if var is None:
            raise ModelError(f"{self.name}: no parameter or variable {path!r}")
        return var


class System(Component):
    """A composition of components: ``add`` parts, ``connect`` their ports, declare outputs
    (``output``)."""

    def __init__(self, name: str = "model", *, description: str = "", **kw):
        super().__init__(name, **kw)
        self.__dict__["description"] = description
        self.__dict__["default_experiment"] = {"t_end": 10.0, "dt": 1e-3}

    def connections(self):
        """Every ``connect()`` below this system, once each, in the order written
        (:class:`hydroflex.wiring.Connection`: system, domain, port paths)."""
        return wiring.connections(self)

    def ports(self):
        """Every port of every component below this system with its domain, variables and
        what it is connected to; ``connected`` False flags the open ones
        (:class:`hydroflex.wiring.PortInfo`)."""
        return wiring.ports(self)

    def _repr_svg_(self):
        """The schematic in a notebook (:mod:`hydroflex.schematic`; None without Graphviz)."""
        try:
            return schematic.svg(self)
        except schematic.SchematicError:
            return None

    def wiring(self) -> str:
        """The ports and connections as text (``hydroflex describe MODEL --connections``)."""
        return wiring.wiring_text(self)
