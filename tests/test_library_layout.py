"""The component library's layout (issue 16 item 5): domains with their connectors in one
place, the oil declared once, the pumps' shared declarations, the renamed rotational parts with
their old names deprecated, and docstring Parameters sections generated from the declarations."""
import importlib
import inspect
import warnings

import numpy as np
import pytest

import hydroflex.components as C
from hydroflex import Component, Param, System, compile_model, simulate
from hydroflex.components import OIL, hydraulic, rotational
from hydroflex.core import Declaration, parameters_section

OLD_ROTATIONAL = ("Flange", "Compliant", "Spring", "Damper", "SpringDamper", "Fixed")


@pytest.mark.parametrize("where", ["hydroflex.components",
                                   "hydroflex.components.rotational",
                                   "hydroflex.components.mechanical.rotational"])
@pytest.mark.parametrize("name", OLD_ROTATIONAL)
def test_old_prefixed_names_import_with_a_deprecation_warning(where, name):
    module = importlib.import_module(where)
    with pytest.warns(DeprecationWarning, match=rf"Rot{name} is deprecated.*"
                                                rf"hydroflex\.components\.rotational\.{name}"):
        old = getattr(module, f"Rot{name}")
    assert old is getattr(rotational, name)            # the same class: isinstance still works


def test_from_import_of_an_old_name_warns_and_builds_the_same_model():
    with pytest.warns(DeprecationWarning):
        from hydroflex.components import RotSpring
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        new = rotational.Spring(c=400.0)                # the new name: silent
    assert isinstance(RotSpring(c=1.0), rotational.Spring)
    runs = []
    for spring in (RotSpring(c=400.0), new):            # the same oscillator from either name
        s = System("osc")
        s.add(fix=rotational.Fixed(), spring=spring, j=C.Inertia(J=0.25, start={"phi": 0.1}))
        s.connect(s.fix.flange, s.spring.flange_a)
        s.connect(s.spring.flange_b, s.j.flange)
        model = compile_model(s)
        assert model.param_values(None)[model.param_index("spring.c")] == 400.0
        runs.append(simulate(s, t_end=0.2, dt=0.01)["j.phi"].values)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0].min() < 0 < runs[0].max()            # it swings (period 2*pi*sqrt(J/c) = 0.16 s)
    with pytest.raises(AttributeError):
        C.RotNothing                                    # noqa: B018


def test_the_new_names_and_old_module_paths_import_silently():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        from hydroflex.components.beam import GBEBeam                  # noqa: F401
        from hydroflex.components.control import PID                  # noqa: F401
        from hydroflex.components.signals import RealInput             # noqa: F401
        from hydroflex.components.translational import Force          # noqa: F401
        from hydroflex.components.valves import ProportionalValve43   # noqa: F401
    assert C.valves.ProportionalValve43 is C.ProportionalValve43
    assert C.signals.RealInput is C.control.interfaces.RealInput


def test_connectors_live_in_one_interfaces_module_per_domain():
    from hydroflex.core import Connector
    homes = {"hydroflex.components.hydraulic.interfaces",
             "hydroflex.components.mechanical.interfaces",
             "hydroflex.components.control.interfaces"}
    found = {}
    for name in dir(C):
        obj = getattr(C, name) if name not in {f"Rot{n}" for n in OLD_ROTATIONAL} else None
        if inspect.isclass(obj) and issubclass(obj, Connector):
            found[name] = obj.__module__
    assert {"HydraulicPort", "Flange", "RotationalFlange", "Frame", "RealInput",
            "RealOutput"} <= set(found)
    assert set(found.values()) <= homes
    assert rotational.Flange is C.RotationalFlange and C.planar.Frame is C.Frame


def test_the_oil_is_declared_once():
    # every oil property of every component comes from OIL: same default, unit and bounds
    users = {"rho": [C.Orifice, C.ReliefValve, C.ProportionalValve43, C.OnOffValve],
             "B_o": [C.Volume, C.PistonVolume, C.Cylinder, C.Accumulator],
             "alpha_air": [C.Volume, C.PistonVolume, C.Cylinder]}
    for prop, classes in users.items():
        spec = OIL.properties[prop]
        for cls in classes:
            d = getattr(cls, prop)
            assert (d.start, d.unit, d.min, d.max) == (spec.value, spec.unit, spec.min,
                                                       spec.max), (cls.__name__, prop)
    # and each stays a parameter of its component, set by its path
    s = System("o")
    s.add(o=C.Orifice(rho=900.0), a=C.Tank(), b=C.Tank(p=2e5))
    s.connect(s.a.port, s.o.a)
    s.connect(s.o.b, s.b.port)
    m = compile_model(s)
    assert m.params[m.param_index("o.rho")].start == 900.0


def test_pumps_share_their_declarations():
    shared = ("n", "V_max", "eta_vol", "T", "C_leak")
    for name in shared:
        base = getattr(hydraulic.DisplacementParams, name)
        assert getattr(C.Pump, name) is base                 # declared once, inherited
        ls = getattr(C.LoadSensingPump, name)
        assert (ls.unit, ls.doc, ls.min, ls.max) == (base.unit, base.doc, base.min, base.max)
    assert C.LoadSensingPump.T.start == 0.03 and C.Pump.T.start == 0.05


def test_declaration_replace_keeps_everything_else():
    d = Param(1.0, unit="s", min=0.5, max=2.0, doc="a time", nominal=1.5)
    e = d.replace(start=1.2)
    assert isinstance(e, Param) and e is not d
    assert (e.start, e.unit, e.min, e.max, e.doc, e.nominal) == (1.2, "s", 0.5, 2.0, "a time",
                                                                  1.5)


def _library_classes():
    seen = set()
    for module in ("hydroflex.components.hydraulic",
                   "hydroflex.components.mechanical.translational",
                   "hydroflex.components.mechanical.rotational",
                   "hydroflex.components.mechanical.planar", "hydroflex.components.mechanical.beam",
                   "hydroflex.components.control.signals"):
        mod = importlib.import_module(module)
        for name, obj in vars(mod).items():
            if inspect.isclass(obj) and issubclass(obj, Component) and obj not in seen:
                seen.add(obj)
                yield obj


def test_every_component_docstring_lists_its_declared_parameters():
    checked = 0
    for cls in _library_classes():
        params = {k: v for klass in reversed(cls.__mro__) for k, v in vars(klass).items()
                  if isinstance(v, Param)}
        doc = cls.__doc__ or ""
        if not params:
            assert "\nParameters\n----------" not in doc, cls.__name__
            continue
        assert doc.count("\nParameters\n----------\n") == 1, cls.__name__
        section = doc.split("\nParameters\n----------\n")[1]
        lines = section.strip().splitlines()
        assert len(lines) == len(params), cls.__name__
        for line, (name, d) in zip(lines, params.items()):
            assert line.startswith(f"{name} [{d.unit}] = {d.start:g}  {d.doc}"), (cls, line)
        assert "Parameters:" not in doc, f"{cls.__name__}: a hand-written Parameters line"
        checked += 1
    assert checked > 40


def test_a_user_component_gets_its_section_and_a_changed_default_shows():
    class Motor(Component):
        """A motor."""
        D = Param(1e-5, unit="m^3/rev", min=0, doc="displacement per revolution")

    class BigMotor(Motor):
        D = Motor.D.replace(start=2e-5)

    assert Motor.__doc__.startswith("A motor.\n\nParameters\n----------\n")
    assert "D [m^3/rev] = 1e-05  displacement per revolution (min 0)" in Motor.__doc__
    assert "D [m^3/rev] = 2e-05  displacement per revolution (min 0)" in BigMotor.__doc__
    assert parameters_section(BigMotor) in BigMotor.__doc__
    assert isinstance(Motor.D, Declaration)
