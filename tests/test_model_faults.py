"""Issue 25 items 5, 6 and 9: singular and odd models, exact CSV, inputs and parameters."""
import numpy as np
import pandas as pd
import pytest

import hydroflex
from hydroflex import Component, ModelError, System, Var, compile_model, der, simulate
from hydroflex.initialize import InitializationError


def test_csv_round_trips_every_float_bit_for_bit(tmp_path):
    """t0 = 1e6 with dt = 1e-4: %.10g wrote 11 distinct time stamps for 101 rows; every float
    column must read back (numpy) to the very same doubles."""
    ds = simulate(hydroflex.load_model("rig"), t0=1e6, t_end=1e6 + 0.01, dt=1e-4)
    path = hydroflex.to_csv(ds, tmp_path / "rig.csv")
    back = pd.read_csv(path)
    t = back["time"].to_numpy()
    assert len(t) == 101 and np.unique(t).size == 101
    for name in ["time", "x", "v", "p"]:
        want = ds[name].values.astype(float)
        np.testing.assert_array_equal(back[name].to_numpy().view(np.int64), want.view(np.int64))
    # numpy's own reader too (an independent parser)
    raw = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(raw[:, 0].view(np.int64), ds["time"].values.view(np.int64))


# ----------------------------------------------------------------------------- item 5


def _pair(second, first=None):
    """x' = -x with two algebraic equations in y, z (``first``: y + z == 1)."""
    class Pair(Component):
        x = Var(1.0)
        y = Var(0.0)
        z = Var(0.0)

        def equations(self):
            yield der(self.x) == -self.x
            yield first(self) if first else self.y + self.z == 1
            yield second(self)
    s = System("pair")
    s.add(c=Pair())
    return s


@pytest.mark.parametrize("alias", [True, False])
def test_dependent_algebraic_equations_are_named_at_initialisation(alias):
    """y + z = 1 with 2y + 2z = 2 simulated to y = -inf, z = inf with no error; now the
    initialisation refuses it and names the dependent equation(s)."""
    s = _pair(lambda c: 2 * c.y + 2 * c.z == 2)
    with pytest.raises(InitializationError, match="singular at the initial point") as err:
        simulate(compile_model(s, alias=alias), t_end=0.01, dt=1e-3)
    text = str(err.value)
    assert "c (Pair)" in text and "2" in text and "c.z" in text
    if not alias:           # both equations stay in the algebraic part: both are named
        assert text.count("c (Pair):") == 2


def test_regular_but_badly_scaled_algebraic_part_is_not_refused():
    """1e9*y + z = 1, y - 1e-9*z = 0 (coefficients twelve decades apart, determinant -2):
    y = 0.5e-9, z = 0.5 analytically; the rank check must let it through."""
    s = _pair(lambda c: c.y - 1e-9 * c.z == 0, lambda c: 1e9 * c.y + c.z == 1)
    ds = simulate(compile_model(s, alias=False), t_end=0.01, dt=1e-3)
    np.testing.assert_allclose(ds["c.z"].values, 0.5, rtol=1e-12)
    np.testing.assert_allclose(ds["c.y"].values, 0.5e-9, rtol=1e-12)


def test_a_constant_equation_compiles():
    """A component whose only equation is y == 3.0 failed with CasADi's 'jacobian' not
    defined for DM."""
    class Three(Component):
        y = Var(0.0)

        def equations(self):
            yield self.y == 3.0
    s = System("three")
    s.add(c=Three())
    ds = simulate(s, t_end=0.01, dt=1e-3)
    assert ds.sizes["time"] == 11 and np.all(ds["c.y"].values == 3.0)


@pytest.mark.parametrize("name", ["time", "run", "status", "error", "warning"])
def test_reserved_output_names_are_refused_at_declaration(name):
    s = System("named")
    s.add(c=Component())
    with pytest.raises(ModelError, match=f"named: output '{name}' would clash"):
        s.output(name, 1.0)


def test_wrong_argument_types_are_named():
    with pytest.raises(TypeError, match=r"compile_model\(system\): expected a System, not str "
                                        r"'rig'.*load_model"):
        compile_model("rig")
    with pytest.raises(TypeError, match="params: key 5 \\(int\\) is not a parameter path"):
        simulate(hydroflex.load_model("rig"), t_end=0.01, dt=1e-3, params={5: 1.0})
