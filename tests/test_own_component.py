"""Writing a component (docs/own_component.md): CasADi's rules broken inside equations()
are errors naming the component, the line and the replacement; a two-port without its law
names itself, not the tank it connects to."""
import math
import re
import warnings

import casadi as ca
import numpy as np
import pytest

from hydroflex import System, compile_model, simulate
from hydroflex.components import HydraulicTwoPort, PressureSource, Tank
from hydroflex.core import ModelError


def _rig(two_port):
    s = System("rig")
    s.add(src=PressureSource(p=50e5), el=two_port, tank=Tank())
    s.connect(s.src.port, s.el.a)
    s.connect(s.el.b, s.tank.port)
    return s


class PythonIf(HydraulicTwoPort):
    def flow(self):
        yield self.q == (1e-9 * self.dp if self.dp > 0 else 0.0)


class PythonMax(HydraulicTwoPort):
    def flow(self):
        yield self.q == 1e-11 * max(self.dp, 0)


class MathSqrt(HydraulicTwoPort):
    def flow(self):
        yield self.q == 1e-8 * math.sqrt(self.dp)


class NumpySqrt(HydraulicTwoPort):
    def flow(self):
        yield self.q == 1e-8 * np.sqrt(self.dp)


class NoLaw(HydraulicTwoPort):
    """A two-port whose author forgot flow()."""


class CasadiLaw(HydraulicTwoPort):
    def flow(self):
        yield self.q == 1e-11 * ca.fmax(self.dp, 0)


@pytest.mark.parametrize("cls, construct, fix", [
    (PythonIf, "if self.dp > 0", "ca.if_else"),
    (PythonMax, "max(self.dp, 0)", "ca.fmax"),
    (MathSqrt, "math.sqrt(self.dp)", "ca.sqrt"),
    (NumpySqrt, "np.sqrt(self.dp)", "ca.sqrt"),
])
def test_python_on_a_symbol_names_component_line_and_replacement(cls, construct, fix):
    with warnings.catch_warnings():
        warnings.simplefilter("error")        # no CasADi FutureWarning escapes either
        with pytest.raises(ModelError) as err:
            compile_model(_rig(cls()))
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"el ({cls.__name__}): equations() uses ")
    assert re.search(r"test_own_component\.py:\d+ `[^`]*" + re.escape(construct), msg), msg
    assert fix in msg


def test_the_rules_are_restored_after_compiling():
    """Outside equations() CasADi behaves as ever (math.sqrt of a symbol is CasADi's NaN)."""
    with pytest.raises(ModelError):
        compile_model(_rig(MathSqrt()))
    assert math.isnan(math.sqrt(ca.SX.sym("x")))


def test_two_port_without_flow_names_itself_not_the_tank():
    with pytest.raises(ModelError) as err:
        compile_model(_rig(NoLaw()))
    msg = str(err.value)
    assert "NoLaw 'el'" in msg and "flow()" in msg
    assert "tank" not in msg


def test_the_replacement_works():
    """The law written with ca.fmax compiles and runs: q = 1e-11 * max(dp, 0)."""
    ds = simulate(_rig(CasadiLaw()), t_end=0.01, dt=0.01)
    dp, q = float(ds["el.dp"][-1]), float(ds["el.q"][-1])
    assert dp > 40e5
    assert q == pytest.approx(1e-11 * dp, rel=1e-12)
