"""Composing one's own machine as a notebook does: edit a value, run again, get the model as it
is now (issue 19); the shipped models' compile cache; initialisation messages."""
import math
import warnings

import numpy as np
import pytest

import hydroflex as hf
from hydroflex import System, compile_model, simulate
from hydroflex.components import P_ATM, Orifice, PressureSource, Tank, Volume

STIFF = dict(B_o=1.5e9, B_h=1e12, alpha_air=1e-6)


def divider(A_in=1e-7, A_out=2e-7, p_start=10e5):
    """100 bar -> orifice o -> chamber -> orifice leak -> tank: a hydraulic pressure divider."""
    s = System("divider")
    s.add(supply=PressureSource(p=100e5), o=Orifice(A=A_in), vol=Volume(V=1e-5, **STIFF,
                                                                        start={"p": p_start}),
          leak=Orifice(A=A_out), tank=Tank())
    s.connect(s.supply.port, s.o.a)
    s.connect(s.o.b, s.vol.port, s.leak.a)
    s.connect(s.leak.b, s.tank.port)
    return s


def divider_pressure(A_in, A_out, p_s=100e5, p_t=P_ATM):
    """Turbulent orifices in series carry one flow: A_in^2 (p_s - p) = A_out^2 (p - p_t)
    (exact for the regularised root to (dp_t/dp)^2/4 ~ 1e-4 at these drops)."""
    return (A_in ** 2 * p_s + A_out ** 2 * p_t) / (A_in ** 2 + A_out ** 2)


def run(s):
    return simulate(s, t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("edit", ["set", "attribute"])
def test_parameter_edit_after_simulate_takes_effect(edit):
    s = divider()
    p1 = float(run(s)["vol.p"][-1])
    assert p1 == pytest.approx(divider_pressure(1e-7, 2e-7), rel=1e-3)
    if edit == "set":
        s.o.set(A=4e-7)
    else:
        s.o.A = 4e-7
    p2 = float(run(s)["vol.p"][-1])
    fresh = float(run(divider(A_in=4e-7))["vol.p"][-1])
    assert p2 == pytest.approx(fresh, rel=1e-9)
    assert p2 == pytest.approx(divider_pressure(4e-7, 2e-7), rel=1e-3)
    assert "o.A = 4e-07" in compile_model(s).summary()


def test_start_edit_after_simulate_recompiles():
    s = divider()
    ds = run(s)
    assert float(ds["vol.p"][0]) == pytest.approx(10e5)
    s.vol.set_start(p=60e5)
    ds2 = run(s)
    assert float(ds2["vol.p"][0]) == pytest.approx(60e5)
    fresh = run(divider(p_start=60e5))
    np.testing.assert_allclose(ds2["vol.p"], fresh["vol.p"], rtol=1e-9)


def test_structure_edit_after_simulate_recompiles():
    s = divider(A_in=4e-7)
    run(s)
    s.add(extra=Orifice(A=2e-7))
    s.connect(s.vol.port, s.extra.a)
    s.connect(s.extra.b, s.tank.port)
    ds = run(s)
    # two equal leaks in parallel: an outlet area of 2*A_out
    assert float(ds["vol.p"][-1]) == pytest.approx(divider_pressure(4e-7, 4e-7), rel=1e-3)


def test_a_held_compiled_model_follows_parameters_and_refuses_when_stale():
    s = divider()
    m = compile_model(s)
    s.o.A = 4e-7
    p = float(simulate(m, t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-8)["vol.p"][-1])
    assert p == pytest.approx(divider_pressure(4e-7, 2e-7), rel=1e-3)
    s.vol.set_start(p=50e5)
    with pytest.raises(hf.ModelError, match="compiled before its System changed"):
        simulate(m, t_end=0.5, dt=0.01)
    assert "STALE" in m.summary()


# ----------------------------------------------------------------------------- compile cache
@pytest.fixture
def model_cache(tmp_path, monkeypatch):
    from hydroflex import model_cache
    monkeypatch.setenv("HYDROFLEX_CACHE", str(tmp_path))
    monkeypatch.delenv("HYDROFLEX_MODEL_CACHE", raising=False)
    model_cache.clear_memory()
    yield model_cache
    model_cache.clear_memory()


def test_shipped_model_compiles_once_per_process_and_once_on_disk(model_cache):
    m1 = model_cache.compiled_model("rig")
    assert m1.stats["origin"] == "compiled"
    assert model_cache.compiled_model("rig") is m1           # the same process: no work
    path = model_cache.cache_path("rig")
    assert path.is_file() and not list(path.parent.glob("*.tmp"))
    model_cache.clear_memory()                                 # as a new process would
    m2 = model_cache.compiled_model("rig")
    assert m2.stats["origin"] == "disk cache"
    fresh = simulate(hf.load_model("rig"), t_end=0.2, dt=0.01)
    again = simulate("rig", t_end=0.2, dt=0.01, params={"orifice.A": 1e-5})
    for name in ("x", "p", "cylinder.v"):
        np.testing.assert_array_equal(again[name], fresh[name])
    assert [fv.path for fv in m2.states] == [fv.path for fv in m1.states]


def test_corrupt_cache_entry_is_ignored_and_rebuilt(model_cache):
    path = model_cache.cache_path("rig")
    path.parent.mkdir(parents=True)
    path.write_bytes(b"\x80\x05 not a pickle")
    with pytest.warns(RuntimeWarning, match="damaged .its content hash is missing"):
        m = model_cache.compiled_model("rig")
    assert m.stats["origin"] == "compiled"
    model_cache.clear_memory()
    assert model_cache.compiled_model("rig").stats["origin"] == "disk cache"


def test_cache_key_follows_the_sources(model_cache, monkeypatch):
    before = model_cache.cache_path("rig")
    monkeypatch.setattr(model_cache, "_SOURCE_HASH", ["0" * 64])
    assert model_cache.cache_path("rig") != before
    assert model_cache.cache_path("rig") != model_cache.cache_path("loader-prop")
    with pytest.raises(hf.ModelError, match="no model 'rigg'"):
        model_cache.compiled_model("rigg")


def test_prune_keeps_the_current_and_the_newest_other_versions(model_cache, tmp_path):
    import os
    folder = tmp_path / "models"
    folder.mkdir()
    now = 1.0e9
    current = model_cache.cache_path("rig")
    current.write_bytes(b"current")
    os.utime(current, (now - 90 * 86400, now - 90 * 86400))   # old, but the current version
    others = {}
    for k, age_days in enumerate([1, 2, 3, 5, 40]):            # five other versions of rig
        path = folder / f"rig-{k:024x}.pkl"
        path.write_bytes(b"old version")
        os.utime(path, (now - age_days * 86400, now - age_days * 86400))
        others[age_days] = path
    young_other_model = folder / f"loader-prop-{7:024x}.pkl"
    young_other_model.write_bytes(b"x")
    os.utime(young_other_model, (now - 86400, now - 86400))
    stranger = folder / "notes.txt"
    stranger.write_text("not an entry")
    hash_file = others[5].with_name(others[5].name + ".sha256")
    hash_file.write_text("0" * 64)
    removed = model_cache.prune(keep=3, max_age_days=30, now=now)
    assert sorted(removed) == sorted([others[3], others[5], others[40]])
    assert not hash_file.exists()                              # an entry goes with its hash
    assert current.exists() and others[1].exists() and others[2].exists()
    assert young_other_model.exists() and stranger.exists()    # per model; non-entries stay
    # by age: with a limit of 1.5 days the 2-day-old version goes, the 1-day-old ones stay
    assert model_cache.prune(keep=3, max_age_days=1.5, now=now) == [others[2]]
    # keep=1: the current entry alone (the old current one too: it is never pruned)
    assert sorted(model_cache.prune(keep=1, now=now)) == sorted([others[1], young_other_model])
    assert sorted(p.name for p in folder.iterdir()) == sorted([current.name, "notes.txt"])


def test_a_new_compile_prunes_the_other_versions(model_cache, tmp_path, monkeypatch):
    folder = tmp_path / "models"
    folder.mkdir()
    stale = [folder / f"rig-{k:024x}.pkl" for k in range(4)]
    for path in stale:
        path.write_bytes(b"old version")
    monkeypatch.setenv("HYDROFLEX_MODEL_CACHE_KEEP", "1")
    model_cache.compiled_model("rig")
    entry = model_cache.cache_path("rig").name          # with its content hash beside it
    assert sorted(p.name for p in folder.iterdir()) == [entry, entry + ".sha256"]


# ----------------------------------------------------------------------------- low pressure
def test_drained_chamber_refills_in_the_hand_calculated_time():
    """A chamber at 0 Pa fed from 100 bar through an orifice refills (it stayed at 0 Pa before
    the floor).  Hand calculation: the entrained air (isothermal, fraction alpha at P_ATM)
    fills the chamber at p_f = alpha*P_ATM; the chamber first rises to p_f at the floor's
    modulus B(p_f) ~ p_f (time V*p_f/(B(p_f)*q) ~ V/q), then compresses the air,
    d(1/p)/dt = -q/(alpha*P_ATM*V) (time V/q again), then the oil (V*p/(B_o*q)).  With the
    orifice flow between q(p = 4 bar) and q(0) while the air dominates (p < 4 bar) the time to
    50 bar lies between 2V/q(0) and 2V/q(4 bar) + V*50 bar/(B_o*q(50 bar))."""
    from scipy.integrate import solve_ivp
    from hydroflex.components import pressure_floor
    V, A, Cd, rho, dp_t, alpha, B_o = 1e-5, 1e-6, 0.7, 850.0, 1e5, 1e-3, 1.5e9
    s = System("refill")
    s.add(src=PressureSource(p=100e5), o=Orifice(A=A, Cd=Cd, rho=rho, dp_t=dp_t),
          vol=Volume(V=V, B_o=B_o, alpha_air=alpha, start={"p": 0.0}))
    s.connect(s.src.port, s.o.a)
    s.connect(s.o.b, s.vol.port)
    ds = simulate(s, t_end=0.3, dt=1e-4, rtol=1e-10, atol=1e-12)
    p, t = ds["vol.p"].values, ds.time.values
    assert p.min() >= 0
    k = int(np.argmax(p > 50e5))
    assert k > 0, "the drained chamber did not refill"
    t50 = float(np.interp(50e5, p[k - 1:k + 1], t[k - 1:k + 1]))

    def q(p):
        dp = 100e5 - p
        return Cd * A * math.sqrt(2 / rho) * dp / (dp * dp + dp_t * dp_t) ** 0.25
    lo = 2 * V / q(0.0)
    hi = 2 * V / q(4e5) + V * 50e5 / (B_o * q(50e5))
    assert lo < t50 < hi
    # the same law integrated independently (scipy LSODA), to the solvers' tolerance
    pf = pressure_floor(alpha)
    assert pf == pytest.approx(alpha * P_ATM)

    def rhs(_, y):
        pe = max(y[0], pf)              # inflow throughout: the floor's modulus below p_f
        return [B_o * pe * pe / (pe * pe + alpha * P_ATM * B_o) / V * q(y[0])]
    hit = lambda _, y: y[0] - 50e5
    hit.terminal = True
    ref = solve_ivp(rhs, [0, 1], [0.0], method="LSODA", rtol=1e-10, atol=1e-6, events=hit)
    assert t50 == pytest.approx(float(ref.t_events[0][0]), rel=1e-4)


def test_drained_cylinder_chamber_refills():
    """The issue's case: a cylinder chamber at 0 Pa (piston held) fed from 100 bar through an
    orifice.  Same hand bound as above with V = A_a*x + V0_a."""
    from hydroflex.components import Cylinder, Fixed
    A, Cd, rho, dp_t, B_o = 1e-6, 0.7, 850.0, 1e5, 1.5e9
    s = System("held")
    s.add(src=PressureSource(p=100e5), o=Orifice(A=A, Cd=Cd, rho=rho, dp_t=dp_t),
          cyl=Cylinder(A_a=1e-3, A_b=5e-4, V0_a=5e-6, B_o=B_o, B_h=1e15,
                       start={"p_a": 0.0, "p_b": P_ATM}),
          ground=Fixed(), rod=Fixed(s0=0.005), tank=Tank())
    s.connect(s.src.port, s.o.a)
    s.connect(s.o.b, s.cyl.a)
    s.connect(s.cyl.b, s.tank.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.rod.flange, s.cyl.flange_b)
    ds = simulate(s, t_end=0.5, dt=1e-4, rtol=1e-10, atol=1e-12)
    p, t = ds["cyl.p_a"].values, ds.time.values
    k = int(np.argmax(p > 50e5))
    assert p.min() >= 0 and k > 0, "the drained chamber did not refill"
    t50 = float(np.interp(50e5, p[k - 1:k + 1], t[k - 1:k + 1]))
    V = 1e-3 * 0.005 + 5e-6
    q = lambda p: Cd * A * math.sqrt(2 / rho) * (100e5 - p) / ((100e5 - p) ** 2 + dp_t ** 2) ** 0.25
    assert 2 * V / q(0.0) < t50 < 2 * V / q(4e5) + V * 50e5 / (B_o * q(50e5))


def _isolated_stroke(x0, v0, p0, alpha=1e-3, B_o=1.5e9, closed="a"):
    """One chamber closed (no port flow; ``closed``), the other on a tank, the rod on a 100 t
    mass moving at v0: the piston strokes the closed chamber at a nearly constant speed (the
    atmosphere's 100 N changes it by 0.4 % in 0.4 s; the reference takes the simulated
    stroke, not v0)."""
    from hydroflex.components import Cylinder, Fixed, Mass
    open_ = "b" if closed == "a" else "a"
    s = System("stroke")
    s.add(cyl=Cylinder(A_a=1e-3, A_b=5e-4, V0_a=1e-5, V0_b=1e-5, V_min=1e-9, B_o=B_o,
                       B_h=1e15, alpha_air=alpha, stroke=0.5,
                       start={f"p_{closed}": p0, f"p_{open_}": P_ATM, "x": x0}),
          ground=Fixed(), m=Mass(m=1e5, start={"s": x0, "v": v0}), tank=Tank())
    s.connect(getattr(s.cyl, open_), s.tank.port)
    s.connect(s.ground.flange, s.cyl.flange_a)
    s.connect(s.cyl.flange_b, s.m.flange)
    return simulate(s, t_end=0.4, dt=1e-3, rtol=1e-10, atol=1e-12)


def test_a_chamber_refills_only_while_the_piston_does_not_enlarge_it():
    """Chamber A closed, the piston moving both ways, then chamber B the same
    (components/hydraulic/interfaces.py, Refilling).  With no port flow dp/B_eff(p) = -dV/V,
    and 1/B_eff = 1/B_o + p_f/p^2
    (p_f = alpha*P_ATM), so from (V1, p1) in the plain law, exactly:
        (p - p1)/B_o - p_f/p + p_f/p1 = ln(V1/V)        (a quadratic in p);
    in the refill law below p_f the modulus is the floor's, B_f = B_o*p_f/(p_f + B_o), so
        p = p1 + B_f*ln(V1/V)   up to p = p_f.
    Retracting (chamber A shrinking) from 0 Pa: it refills, B_f*ln(V0/V) to p_f at
    V0*exp(-p_f/B_f), then the plain law (113 Pa at the end; without the refill it stays at
    0 Pa).  Extending (chamber A growing) from 1000 Pa: the plain law throughout, asymptotic
    to 0 Pa, below p_f at the end (72 Pa; with the floor's modulus it would go negative)."""
    B_o, alpha = 1.5e9, 1e-3
    p_f = alpha * P_ATM
    B_f = B_o * p_f / (p_f + B_o)

    def plain(V, V1, p1):               # the positive root, in its cancellation-free form
        c1 = p_f / p1 - p1 / B_o - np.log(V1 / V)
        d = np.sqrt(c1 * c1 + 4 * p_f / B_o)
        return np.where(c1 > 0, 2 * p_f / (c1 + np.abs(d)), (d - c1) * B_o / 2)

    # (closed chamber, x0, v0, p0): A shrinking from 0 Pa, A growing from 1000 Pa; B the same
    # (B = 5e-4*(0.5 - x) + 1e-5 m^3: shrinking while the piston extends)
    for closed, x0, v0, p0 in [("a", 0.05, -0.1, 0.0), ("a", 0.02, 0.2, 1000.0),
                               ("b", 0.42, 0.18, 0.0), ("b", 0.40, -0.5, 1000.0)]:
        ds = _isolated_stroke(x0, v0, p0, alpha, B_o, closed)
        p = ds[f"cyl.p_{closed}"].values
        x = ds["cyl.x"].values
        V = 1e-3 * x + 1e-5 if closed == "a" else 5e-4 * (0.5 - x) + 1e-5
        assert abs(V[-1] / V[0] - 1) > 0.6          # a long stroke, both ways
        if V[-1] < V[0]:
            V_f = V[0] * math.exp(-p_f / B_f)
            assert V[-1] < V_f                      # crosses p_f: both laws are used
            ref = np.where(V > V_f, B_f * np.log(V[0] / V), plain(V, V_f, p_f))
        else:
            ref = plain(V, V[0], p0)
            assert ref[-1] < p_f and p.min() >= 0
        # measured 9e-5 Pa (atol 1e-12 on p scaled by its nominal 1e6: 1e-6 Pa a step);
        # the branches differ by ~100 Pa; x10 margin
        np.testing.assert_allclose(p, ref, rtol=0, atol=1e-3)


def test_steady_start_on_a_drained_chamber_warns():
    s = System("closed")
    s.add(vol=Volume(V=1e-5))                      # closed: any pressure is an equilibrium
    with pytest.warns(hf.InitializationWarning, match=r"vol\.p = 0 \(at its minimum 0 Pa\)"):
        simulate(s, t_end=0.01, dt=1e-3, init="steady", start={"vol.p": 0.0})


def test_steady_start_far_from_the_guess_of_a_decided_equilibrium_is_silent():
    s = divider()                  # equilibrium 20.8 bar, the only one; guess 80 bar
    with warnings.catch_warnings():
        warnings.simplefilter("error", hf.InitializationWarning)
        ds = simulate(s, t_end=0.01, dt=1e-3, init="steady", start={"vol.p": 80e5})
    assert float(ds["vol.p"][0]) == pytest.approx(divider_pressure(1e-7, 2e-7), rel=1e-3)


def test_steady_start_far_from_the_guess_where_the_guess_chose_warns():
    # the two-link arm without a pressure guess and without the components' hints: the sealed
    # chamber's pressure is free in the steady equations, and the plain solve takes the
    # family's point nearest the default guess (atmospheric): the arm on its end stop
    from hydroflex.initialize import initial_point
    from hydroflex.machines import examples as ex
    # on the solver path: on the eliminated system the plain solve raises instead of landing,
    # so the warning would not be reached. Not a noise floor there (the solver path's point
    # has a scaled residual of 1e-15 in the eliminated equations, their rounding ~3e-16): from
    # this guess the damped Gauss-Newton ends in a local minimum of the residual that is no
    # root, near joint1.phi_rel = 1.64 rad (1.5e-7 after its 400 evaluations; the polish
    # steps then cycle between 3e-6 and 2e-3)
    m = compile_model(ex.two_link_arm(), linear_blocks="solver")
    with pytest.warns(hf.InitializationWarning,
                      match=r"joint1\.phi_rel = .*far from the guess 0\.5 rad; the equations "
                            r"leave cyl\.cyl\.p_a free"):
        x0, _, _ = initial_point(m, m.param_values(), np.zeros(m.u.numel()), mode="steady",
                                 hints=False)
    phi = x0[[fv.path for fv in m.states].index("joint1.phi_rel")]
    assert phi < 0.0                                     # below the guess, on the stop


# ----------------------------------------------------------------------------- init messages
def test_initialisation_error_names_the_equation_and_what_to_try():
    s = divider()
    with pytest.raises(hf.InitializationError) as err:
        simulate(s, t_end=0.01, dt=1e-3, init="steady", fix={"vol.p": 50e5})
    msg = str(err.value)
    assert "der(vol.p) = 0" in msg and "start value vol.p" in msg
    assert "guess=" in msg and "fix=" in msg and "free=" in msg
    assert "#" not in msg                   # no CasADi symbol names


def test_unconnected_signal_input_warns_once_with_its_path():
    from hydroflex.components import Pump
    s = System("pump")
    s.add(tank=Tank(), pump=Pump(V_max=10e-6), load=PressureSource(p=50e5))
    s.connect(s.tank.port, s.pump.a)
    s.connect(s.pump.b, s.load.port)
    with pytest.warns(hf.InputWarning, match=r"pump\.V_cmd\.u \(held at 0"):
        simulate(s, t_end=0.01, dt=1e-3)
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", hf.InputWarning)
        simulate(s, t_end=0.01, dt=1e-3)                            # once per model
        simulate(s, t_end=0.01, dt=1e-3, inputs={"pump.V_cmd.u": 5e-6})


def test_an_input_with_its_start_given_is_held_quietly_at_it():
    from hydroflex.components import Pump
    s = System("pump")
    s.add(tank=Tank(), pump=Pump(V_max=10e-6, start={"V_cmd.u": 5e-6}),
          pump2=Pump(V_max=10e-6), load=PressureSource(p=50e5))
    s.connect(s.tank.port, s.pump.a, s.pump2.a)
    s.connect(s.pump.b, s.pump2.b, s.load.port)
    with pytest.warns(hf.InputWarning) as caught:
        res = simulate(s, t_end=0.01, dt=1e-3, variables="all")
    messages = " ".join(str(w.message) for w in caught)
    assert "pump2.V_cmd.u" in messages and "pump.V_cmd.u" not in messages
    assert np.all(res["pump.V_cmd.u"].values == 5e-6)        # held at its declared start


@pytest.mark.parametrize("name", ["rig", "loader-prop", "loader-digital"])
def test_a_plain_simulate_of_a_shipped_model_is_quiet(name):
    """The shipped models declare the values their inputs rest at (valves closed, no load)."""
    import warnings
    model = hf.compile_model(hf.load_model(name))
    assert all(fv.start_given for fv in model.inputs), \
        [fv.path for fv in model.inputs if not fv.start_given]
    with warnings.catch_warnings():
        warnings.simplefilter("error", hf.InputWarning)
        simulate(model, t_end=0.01, dt=1e-3)


# ----------------------------------------------------------------------------- angles shown
def test_wrap_angle_into_the_half_open_turn():
    from hydroflex.units import wrap_angle
    deg = np.array([1470.0, 180.0, -180.0, 540.0, -181.0, 0.0, -0.0, 359.0])
    np.testing.assert_allclose(wrap_angle(deg, "deg"), [30, 180, 180, 180, 179, 0, 0, -1],
                               atol=1e-12)
    assert wrap_angle(-math.pi, "rad") == pytest.approx(math.pi)


def test_angles_are_wrapped_for_display_and_continuous_in_the_results():
    from hydroflex.components import Inertia
    from hydroflex.results import display
    phi0, w = math.radians(1470.0), 2 * math.pi * 1.3        # 4 turns and 30 deg; 1.3 rev/s
    s = System("spin")
    s.add(shaft=Inertia(J=1.0, start={"phi": phi0, "w": w}))
    ds = simulate(s, t_end=2.0, dt=1e-2, rtol=1e-10, atol=1e-10)
    t, phi = ds.time.values, ds["shaft.phi"].values
    np.testing.assert_allclose(phi, phi0 + w * t, rtol=1e-9)  # raw: continuous, unwrapped
    shown = display(ds)["shaft.phi"]
    assert shown.attrs["units"] == "deg" and "wrapped" in shown.attrs
    ok = np.isfinite(shown.values)
    assert np.all((shown.values[ok] > -180) & (shown.values[ok] <= 180))
    assert float(shown[0]) == pytest.approx(30.0, abs=1e-9)
    # the shown angle is the continuous one less whole turns; NaN only at the wraps (2.6 turns
    # from 30 deg pass +-180 deg three times)
    turns = (np.degrees(phi[ok]) - shown.values[ok]) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
    assert np.sum(~ok) == 3
    assert ds["shaft.w"].attrs["units"] == "rad/s" and \
        np.array_equal(display(ds)["shaft.w"].values, ds["shaft.w"].values)   # a rate: as is
    text = compile_model(s).summary()
    assert "shaft.phi start 0.523599 [rad] (30 deg) wrapped from 25.6563 (+4 turns)" in text


def test_a_cache_entry_carries_the_model_s_own_start(model_cache):
    m = model_cache.compiled_model("rig")
    solved = simulate("rig", t_end=0.2, dt=0.01)               # its start solved in-process
    model_cache.clear_memory()
    loaded = model_cache.compiled_model("rig")
    assert loaded.stats["origin"] == "disk cache" and loaded is not m
    assert len(loaded.cache["initial_points"]) == 1             # found, not solved again
    again = simulate("rig", t_end=0.2, dt=0.01)
    for name in solved.data_vars:
        np.testing.assert_array_equal(again[name].values, solved[name].values)


# ----------------------------------------------------------------------------- result files
def test_cli_writes_the_outputs_or_every_variable(tmp_path):
    import xarray as xr

    from hydroflex.cli import main
    from hydroflex.results import output_names
    ref = simulate("rig", t_end=0.05, dt=0.01)
    outputs = output_names(ref)
    assert 0 < len(outputs) < len(ref.data_vars)
    for extra, expect in (([], outputs), (["--variables", "all"], list(ref.data_vars))):
        out = tmp_path / f"r{len(extra)}.nc"
        assert main(["simulate", "rig", "--t-end", "0.05", "--dt", "0.01", "--out", str(out),
                     *extra]) == 0
        with xr.open_dataset(out) as back:
            assert sorted(back.data_vars) == sorted(expect)
            for name in expect:                                # netCDF-3 holds float64 exactly
                np.testing.assert_array_equal(back[name].values, ref[name].values)
                assert back[name].attrs["units"] == ref[name].attrs["units"]
            assert back.attrs["outputs"] == ref.attrs["outputs"]


def test_a_start_that_warns_is_not_stored_so_the_run_still_warns():
    from hydroflex.model_cache import own_start
    s = System("closed")
    s.add(vol=Volume(V=1e-5, start={"p": 0.0}))       # a closed chamber at 0 Pa
    s.default_experiment["init"] = "steady"
    m = compile_model(s)
    assert own_start(m) == {}
    with pytest.warns(hf.InitializationWarning, match="at its minimum"):
        simulate(m, t_end=0.01, dt=1e-3)
