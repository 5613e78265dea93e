"""The shipped models, by name: ``load_model("rig")`` returns a fresh System."""
from __future__ import annotations

from .core import ModelError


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
    """A new instance of the shipped model ``name``."""
    try:
        return MODELS[name]()
    except KeyError:
        raise ModelError(f"no model {name!r}; shipped models: {sorted(MODELS)}") from None
