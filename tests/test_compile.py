"""The compiler: index reduction against hand-reduced equivalents, and errors in user words."""
import ast

import casadi as ca
import numpy as np
import pytest

import hydroflex
from hydroflex import (Component, ModelError, Param, StructureError, System, Var, compile_model,
                       der, simulate)
from hydroflex.components import (Cylinder, Damper, Fixed, FlowSource, Mass, Orifice,
                                  PressureSource, Rod, Spring, Tank, Volume)


def test_two_volumes_connected_directly_equal_one_volume():
    """Index 2 (two pressure states, one node): must match a single volume of V1 + V2."""
    def build(volumes):
        s = System("vols")
        s.add(src=FlowSource(Q=2e-5))
        for k, V in enumerate(volumes):
            s.add(f"v{k}", Volume(V=V, start={"p": 20e5} if k == 0 else None))
        s.connect(s.src.port, *[getattr(s, f"v{k}").port for k in range(len(volumes))])
        return s
    two, one = build([1e-4, 3e-4]), build([4e-4])
    c = compile_model(two)
    # one pressure state; the flow that splits between the two volumes is one algebraic
    # unknown: each volume's refill switch (a drained chamber being filled, components/
    # hydraulic.py) depends on its own inflow, so the split is not solved symbolically
    assert len(c.states) == 1 and len(c.algebraics) <= 1
    assert "(Pantelides): 1 equation(s) differentiated" in "\n".join(c.log)
    a = simulate(two, t_end=1.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    b = simulate(one, t_end=1.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(a["v0.p"], b["v0.p"], rtol=1e-8)
    np.testing.assert_allclose(a["v1.p"], a["v0.p"], rtol=1e-12)
    # the flow splits in proportion to the volumes (same B because both have V_h = 0)
    np.testing.assert_allclose(a["v1.port.q"] / a["v0.port.q"], 3.0, rtol=1e-6)


def _cylinder_on_mass(separate_mass: bool):
    s = System("lift")
    cyl = Cylinder(A_a=2e-3, A_b=1e-3, V0_a=1e-4, alpha_air=1e-9, Fs=0, Fc=0, kv=500)
    s.add(supply=PressureSource(p=60e5), o=Orifice(A=2e-6), cyl=cyl, ground=Fixed(), vent=Tank())
    s.connect(s.supply.port, s.o.a)
    s.connect(s.o.b, s.cyl.a)
    s.connect(s.cyl.b, s.vent.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    if separate_mass:
        s.add(load=Mass(m=300.0, g_s=-9.81))
        s.connect(s.cyl.flange_b, s.load.flange)
    return s


def test_cylinder_rod_rigidly_connected_to_a_separate_mass():
    """The rod's stroke and the load's position are both states until index reduction; the
    result must equal the hand-reduced single ODE (scipy, written out below)."""
    from scipy.integrate import solve_ivp
    s = _cylinder_on_mass(True)
    c = compile_model(s)
    assert len(c.states) == 3          # p_a and one position/velocity pair
    ds = simulate(s, t_end=0.5, dt=1e-3, rtol=1e-10, atol=1e-10,
                  start={"cyl.x": 0.1, "cyl.p_a": 20e5, "load.v": 0.0})
    P_ATM, A, m, g, V0 = 1.01325e5, 2e-3, 300.0, 9.81, 1e-4
    kq = 0.7 * 2e-6 * np.sqrt(2 / 850)

    def f(t, y):
        x, v, p = y
        V = A * x + V0
        dp = 60e5 - p
        q = kq * dp / (dp * dp + 1e10) ** 0.25
        return [v, ((p - P_ATM) * A - 500 * v - m * g) / m, 1.5e9 / V * (q - A * v)]
    ref = solve_ivp(f, (0, 0.5), [0.1, 0.0, 20e5], method="Radau", rtol=1e-11, atol=1e-12,
                    t_eval=ds.time.values)
    np.testing.assert_allclose(ds["cyl.x"], ref.y[0], atol=1e-7)
    np.testing.assert_allclose(ds["load.s"], ref.y[0], atol=1e-7)
    np.testing.assert_allclose(ds["cyl.p_a"], ref.y[2], rtol=1e-5)


def test_two_masses_joined_by_a_rigid_rod():
    """Index 3: equals one mass m1 + m2 on the spring, and the rod length holds exactly."""
    s = System("rod")
    s.add(ground=Fixed(), spring=Spring(c=4e4, s_rel0=0.5), m1=Mass(m=3.0, start={"s": 0.6}),
          rod=Rod(L=0.25), m2=Mass(m=5.0))
    s.connect(s.ground.flange, s.spring.flange_a)
    s.connect(s.spring.flange_b, s.m1.flange, s.rod.flange_a)
    s.connect(s.rod.flange_b, s.m2.flange)
    c = compile_model(s)
    assert len(c.states) == 2 and c.is_ode
    ds = simulate(s, t_end=1.0, dt=1e-3, rtol=1e-10, atol=1e-10)
    w = np.sqrt(4e4 / 8.0)
    t = ds.time.values
    np.testing.assert_allclose(ds["m1.s"], 0.5 + 0.1 * np.cos(w * t), atol=1e-7)
    np.testing.assert_allclose(ds["m2.s"] - ds["m1.s"], 0.25, atol=1e-12)
    np.testing.assert_allclose(ds["m2.v"], ds["m1.v"], atol=1e-10)
    # the rod's tension f pulls m2 (at flange_b) toward flange_a: m2 * a = -f
    a = -0.1 * w * w * np.cos(w * t)
    np.testing.assert_allclose(ds["rod.f"], -5.0 * a, rtol=1e-5, atol=1e-3)


def test_spring_mass_sign_convention_static_deflection():
    s = System("hang")
    s.add(ground=Fixed(), spring=Spring(c=1e4, s_rel0=1.0), m=Mass(m=10.0, g_s=-9.81),
          d=Damper(d=500.0))
    s.connect(s.ground.flange, s.spring.flange_a, s.d.flange_a)
    s.connect(s.spring.flange_b, s.m.flange, s.d.flange_b)
    ds = simulate(s, t_end=1.0, dt=1e-2, init="steady")
    assert float(ds["m.s"][0]) == pytest.approx(1.0 - 10 * 9.81 / 1e4, rel=1e-10)
    assert float(ds["spring.f"][0]) == pytest.approx(-98.1, rel=1e-10)   # compressed


def test_summary_lists_states_parameters_and_steps():
    c = compile_model(_cylinder_on_mass(True))
    text = c.summary()
    for piece in ("states:", "cyl.p_a", "parameters:", "o.A = 2e-06", "Pantelides",
                  "BLT", "equations after flattening"):
        assert piece in text


# ----------------------------------------------------------------------------- errors
class Lonely(Component):
    """A variable with no equation."""
    x = Var(0.0)
    y = Var(0.0)

    def equations(self):
        yield der(self.x) == -self.x


class TooMany(Component):
    x = Var(1.0)

    def equations(self):
        yield der(self.x) == -self.x
        yield self.x == 2.0


class Singular(Component):
    a = Var(0.0)
    b = Var(0.0)
    c = Var(0.0)

    def equations(self):
        yield self.a + self.b == 1.0
        yield 2 * self.a + 2 * self.b == self.c * 0 + 2.0   # structurally misses c
        yield self.a - self.b == 0.0


def _system(comp, name="bad"):
    s = System(name)
    s.add(part=comp)
    return s


def test_underdetermined_names_the_variable():
    with pytest.raises(StructureError, match=r"under-determined.*part\.y"):
        compile_model(_system(Lonely()))


def test_overdetermined_names_the_equations():
    with pytest.raises(StructureError) as err:
        compile_model(_system(TooMany()))
    assert "over-determined" in str(err.value)
    assert "part (TooMany)" in str(err.value) and "part.x" in str(err.value)


def test_structurally_singular_subset_is_reported():
    with pytest.raises(StructureError, match=r"part\.c"):
        compile_model(_system(Singular()))


def test_connecting_different_domains_is_refused():
    s = System("mixed")
    s.add(v=Volume(), m=Mass())
    with pytest.raises(ModelError, match=r"cannot connect v\.port .* m\.flange"):
        s.connect(s.v.port, s.m.flange)


def test_parameter_out_of_bounds_names_it():
    with pytest.raises(ModelError, match=r"Volume.*V = -0\.001 is below its minimum"):
        Volume(V=-1e-3)
    s = System("s")
    s.add(v=Volume(), src=FlowSource())
    s.connect(s.v.port, s.src.port)
    with pytest.raises(ModelError, match=r"parameter v\.V = -1 is below its minimum"):
        simulate(s, 1.0, 0.1, params={"v.V": -1})
    with pytest.raises(ModelError, match=r"no parameter 'v\.Vx'"):
        simulate(s, 1.0, 0.1, params={"v.Vx": 1})
    with pytest.raises(ModelError, match=r"Volume .* has no parameter 'Q'"):
        s.v.Q = 3


def test_equation_not_written_with_double_equals():
    class Bad(Component):
        x = Var(0.0)

        def equations(self):
            yield der(self.x) - 1.0

    with pytest.raises(ModelError, match=r"part \(Bad\).*not of the form lhs == rhs"):
        compile_model(_system(Bad()))


def test_der_of_parameter_is_refused():
    class Bad(Component):
        k = Param(1.0)
        x = Var(0.0)

        def equations(self):
            yield der(self.x) == der(self.k)

    with pytest.raises(ModelError, match=r"der\(\).*not a variable"):
        compile_model(_system(Bad()))


def test_recompile_only_after_structural_change():
    s = _cylinder_on_mass(True)
    c1 = compile_model(s)
    s.o.A = 3e-6                       # a parameter value: no rebuild
    assert compile_model(s) is c1
    s.add(extra=Mass(m=1.0))
    s.connect(s.extra.flange, s.load.flange)
    assert compile_model(s) is not c1


def test_two_cylinders_on_one_node_conserve_oil():
    """Two piston chambers joined directly (index 2) with a leak to tank: the explicit
    solution of the node's linear block must keep the flow balance (a symbolic solve
    without pivoting lost it to cancellation and the run exploded)."""
    s = System("node")
    s.add(c1=Cylinder(A_a=2e-3, A_b=1e-3, Fs=0, Fc=0, kv=100, start={"x": 0.2, "p_a": 20e5}),
          c2=Cylinder(A_a=1e-3, A_b=5e-4, Fs=0, Fc=0, kv=100, start={"x": 0.1}),
          m1=Mass(m=100, g_s=-9.81), m2=Mass(m=50, g_s=-9.81), ground=Fixed(),
          leak=Orifice(A=1e-7), tank=Tank(), v1=Tank(), v2=Tank())
    s.connect(s.ground.flange, s.c1.flange_a, s.c2.flange_a)
    s.connect(s.c1.flange_b, s.m1.flange)
    s.connect(s.c2.flange_b, s.m2.flange)
    s.connect(s.c1.a, s.c2.a, s.leak.a)
    s.connect(s.leak.b, s.tank.port)
    s.connect(s.c1.b, s.v1.port)
    s.connect(s.c2.b, s.v2.port)
    ds = simulate(s, t_end=0.5, dt=1e-3, rtol=1e-9, atol=1e-9)
    node = ds["c1.a.q"] + ds["c2.a.q"] + ds["leak.a.q"]
    assert float(np.abs(node).max()) < 1e-12
    np.testing.assert_allclose(ds["c2.p_a"], ds["c1.p_a"])
    assert 0.0 < float(ds["c1.x"].min()) and float(ds["c1.x"].max()) < 0.21   # stays physical


def test_unknown_parameter_suggests_case_insensitive_and_close_paths():
    model = compile_model(hydroflex.load_model("rig"))
    for wrong in ("orifice.a", "orifice.Area"):
        with pytest.raises(ModelError, match=rf"no parameter '{wrong}'; did you mean one of "
                                             r"\['orifice\.A'"):
            model.param_index(wrong)
    with pytest.raises(ModelError, match=r"'load\.mass'; did you mean .*'load\.m'"):
        model.param_values({"load.mass": 1.0})
    with pytest.raises(ModelError) as err:
        model.param_index("cylinder.a")
    close = ast.literal_eval(str(err.value).split("did you mean one of ")[1].rstrip("?"))
    assert 0 < len(close) <= 6


# --------------------------------------------------------------------------- batched stages
def _fourbar():
    """The four-bar of test_planar (a closed planar loop)."""
    from hydroflex.components import planar as pl
    s = System("fourbar")
    s.add(g2=pl.Fixed(), g4=pl.Fixed(x0=0.9), j2=pl.Revolute(c=0.05), j3=pl.Revolute(),
          j4=pl.Revolute(), j5=pl.Revolute(),
          crank=pl.Bar(m=2.0, L=0.3, start={"phi": 1.0}),
          coupler=pl.Bar(m=3.0, L=1.0, guess={"x": 0.6, "y": 0.6, "phi": -0.1}),
          rocker=pl.Bar(m=2.5, L=0.8, guess={"x": 0.95, "y": 0.4, "phi": 1.6}))
    s.crank.set_start(fixed=False, x=0.3 / 2 * np.cos(1.0), y=0.3 / 2 * np.sin(1.0))
    for a, b in [(s.g2.frame, s.j2.frame_a), (s.j2.frame_b, s.crank.frame_a),
                 (s.crank.frame_b, s.j3.frame_a), (s.j3.frame_b, s.coupler.frame_a),
                 (s.coupler.frame_b, s.j4.frame_a), (s.j4.frame_b, s.rocker.frame_b),
                 (s.rocker.frame_a, s.j5.frame_b), (s.j5.frame_a, s.g4.frame)]:
        s.connect(a, b)
    return s


def _cantilever():
    """A GBE beam (n = 3) clamped at a Fixed, with a tip mass."""
    from hydroflex.components import planar as pl
    from hydroflex.components.beam import GBEBeam
    s = System("cantilever")
    s.add(ground=pl.Fixed(), beam=GBEBeam(n=3, L=1.0, M=2.0, g=(0.0, -9.81)),
          tip=pl.PointMass(m=1.0, g_y=-9.81, guess={"x": 1.0, "y": 0.0}))
    s.connect(s.ground.frame, s.beam.frame_a)
    s.connect(s.beam.frame_b, s.tip.frame)
    return s


def _assert_same_model(make, linear_blocks, points=2):
    """compile_model (batched alias elimination and BLT) builds the model that the
    one-equation-at-a-time reference builds: the same states, algebraic variables, log and
    pivots, and the same functions at random points.  The two build the same formulas in
    the same order, so the values agree to rounding (1e-12 relative, far above the 1e-16 of
    a reordered sum and far below any modelling difference)."""
    from hydroflex.compile import compile_reference
    ref = compile_reference(make(), linear_blocks=linear_blocks)
    new = compile_model(make(), linear_blocks=linear_blocks)
    assert [v.path for v in new.states] == [v.path for v in ref.states]
    assert [v.path for v in new.algebraics] == [v.path for v in ref.algebraics]
    assert [v.path for v in new.variables] == [v.path for v in ref.variables]
    assert new.log == ref.log
    assert new.pivot_names == ref.pivot_names
    rng = np.random.default_rng(3)
    for _ in range(points):
        x = np.array([v.start for v in ref.states]) + 1e-3 * rng.standard_normal(ref.x.numel())
        z = np.array([v.start for v in ref.algebraics]) + 1e-3 * rng.standard_normal(ref.z.numel())
        args = (0.2, x, z, 0.1 * rng.standard_normal(ref.u.numel()), ref.param_values())
        for f in ("ode", "alg", "vars", "out"):
            a, b = (np.asarray(m.function(f)(*args), float).ravel() for m in (ref, new))
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.max(np.abs(a), initial=1))
        jac = [np.asarray(ca.Function("J", [m.t, m.x, m.z, m.u, m.p], [ca.jacobian(
            ca.vertcat(m.ode, m.alg), ca.vertcat(m.x, m.z))])(*args), float) for m in (ref, new)]
        np.testing.assert_allclose(jac[1], jac[0], rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(jac[0]), initial=1))


@pytest.mark.parametrize("make", [lambda: hydroflex.load_model("rig"), _fourbar, _cantilever],
                         ids=["rig", "fourbar", "gbe-beam"])
@pytest.mark.parametrize("linear_blocks", ["eliminate", "solver"])
def test_batched_stages_build_the_reference_model(make, linear_blocks):
    _assert_same_model(make, linear_blocks)


@pytest.mark.parametrize("linear_blocks",
                         ["eliminate", pytest.param("solver", marks=pytest.mark.slow)])
def test_batched_stages_build_the_reference_loader(linear_blocks):
    _assert_same_model(lambda: hydroflex.load_model("loader-digital"), linear_blocks, points=1)


def test_the_passes_one_by_one_hand_on_balanced_structures():
    """The compiler's passes called one by one (the four-bar needs index reduction): each
    structure is balanced as its pass promises (as many equations as variable families;
    after Pantelides as many equations not differentiated further as variables without a
    derivative; a perfect matching after
    state selection; every unknown solved explicitly or left implicit), and the model they
    assemble is the one compile_model builds (the same passes in the same order: the same
    numbers exactly)."""
    from hydroflex.compile.aliases import eliminate_aliases
    from hydroflex.compile.assemble import assemble
    from hydroflex.compile.base import Options
    from hydroflex.compile.blt import sort_and_solve
    from hydroflex.compile.flatten import flatten
    from hydroflex.compile.index import reduce_index
    from hydroflex.compile.states import select_states
    system = _fourbar()
    flat = flatten(system)
    assert len(flat.eqs) == sum(fv.level == 0 for fv in flat.vars)
    n_flat = len(flat.eqs)
    af = eliminate_aliases(flat)
    assert af.aliases and len(af.flat.eqs) < n_flat
    assert len(af.flat.eqs) == sum(fv.level == 0 and fv.sym.name() not in af.aliases
                                   for fv in af.flat.vars)
    ir = reduce_index(af)
    differentiated = [e for e in ir.E if e.level > 0]
    assert differentiated                                   # the loop's position constraints
    assert all(ir.E[ir.B[i]].level == ir.E[i].level + 1 for i in range(len(ir.E)) if ir.B[i] >= 0)
    # Pantelides' matching: the highest derivatives of the equations and of the variables
    assert sum(b < 0 for b in ir.B) == sum(a < 0 for a in ir.A) == len(af.flat.eqs)
    ss = select_states(ir)
    assert sorted(ss.eq_of.values()) == list(range(len(ss.E)))
    assert sorted(ss.states + ss.unknowns) == list(range(len(ss.V)))
    sv = sort_and_solve(ss, Options())
    assert sv.n_explicit + len(sv.z) == len(sv.unknowns)
    model = assemble(sv, system, Options())
    ref = compile_model(_fourbar())
    assert [v.path for v in model.states] == [v.path for v in ref.states]
    assert model.log == ref.log
    rng = np.random.default_rng(5)
    x = np.array([v.start for v in ref.states]) + 1e-3 * rng.standard_normal(ref.x.numel())
    z = np.array([v.start for v in ref.algebraics])
    args = (0.1, x, z, np.zeros(ref.u.numel()), ref.param_values())
    for f in ("ode", "alg", "vars", "out"):
        np.testing.assert_array_equal(np.asarray(model.function(f)(*args)),
                                      np.asarray(ref.function(f)(*args)))
