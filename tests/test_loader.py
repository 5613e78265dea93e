"""The loader's mechanics (work in progress): static equilibrium against hand statics."""
import json

import numpy as np
import pytest

import hydroflex as hf
from hydroflex.machines.loader import CHASSIS, GEOMETRY, mechanics_only

G = 9.81


@pytest.mark.slow
def test_loader_mechanics_start_at_rest_with_the_weight_on_the_tyres():
    s = mechanics_only()
    model = hf.compile_model(s)
    # pitch, heave, boom, tool and the ten GBE joints (twice: angle and rate) and six chamber
    # pressures
    assert len(model.states) == 2 * (4 + GEOMETRY["flex_n"]) + 6
    ds = hf.simulate(s, 0.5, 1e-3, init="steady",
                     free=["*.cyl.p_a", "*.cyl.p_b"],
                     fix={"boom_joint.phi_rel": GEOMETRY["boom_angle0"], "attachment.phi": 0.0,
                          "lift.cyl.p_b": 10e5, "tilt.cyl.p_b": 10e5, "stab.cyl.p_b": 10e5,
                          "stab.cyl.p_a": 10e5})
    masses = [p.start for p in model.params if p.path.endswith(".m")]
    weight = G * sum(masses)
    reactions = float(ds["ground.frame.fy"][0] + ds["rear_ground.frame.fy"][0])
    assert reactions == pytest.approx(-weight, rel=1e-8)          # the ground carries it all
    # tyres compressed by their share of the weight (k of an axle pair)
    assert float(ds["front_tyre.deflection"][0]) == pytest.approx(
        float(ds["front_tyre.spring.f"][0]) / CHASSIS["tyre_k"], rel=1e-6)
    assert float(ds["front_tyre.deflection"][0]) < 0 and float(ds["rear_tyre.deflection"][0]) < 0
    # nothing moves: closed chambers hold the boom
    for name in ("boom_joint.phi_rel", "attachment.phi", "pitch.phi_rel", "load.y"):
        assert np.ptp(ds[name].values) < 1e-8, name


@pytest.mark.slow
def test_loader_prop_holds_at_rest_and_tilts_on_command():
    from hydroflex.machines.loader import CYLINDERS, loader_prop
    s = loader_prop()
    rest = hf.simulate(s, 2.0, 1e-3, variables="outputs")
    # valves closed: only the valves' leakage moves the cylinders, at most two leaking edges
    # (A-T, A-P) draining the piston side at its holding pressure
    par = json.loads(rest.attrs["parameters"])
    for name, cyl in (("lift_x", "lift"), ("tilt_x", "tilt")):
        v = {k: par[f"{cyl}_valve.{k}"] for k in ("Cd", "A_leak", "rho")}
        dp = float(rest[f"{cyl}_pA"].max()) - 1e5
        q_leak = 2 * v["Cd"] * v["A_leak"] * np.sqrt(2 * dp / v["rho"])
        bound = 2.0 * q_leak / CYLINDERS[cyl]["A_a"]
        assert np.ptp(rest[name].values) < bound, name
    assert np.ptp(rest["tyre_front"].values) < 1e-6
    assert float(rest["tyre_front"][0]) < 0 and float(rest["tyre_rear"][0]) < 0
    # 0.2 on the tilt valve for 2 s: the tilt cylinder extends, the supply follows the load
    # pressure plus the LS margin, and everything stays inside its stroke
    step = ([0, 2, 2, 4, 4, 10], [0, 0, 0.2, 0.2, 0, 0])
    run = hf.simulate(s, 10.0, 1e-3, inputs={"tilt_valve.cmd.u": step},
                      variables="outputs")
    dx = float(run["tilt_x"][-1] - run["tilt_x"][0])
    assert dx > 0.01
    moving = run.sel(time=slice(2.5, 3.9))
    assert float((moving["p_supply"] - moving["tilt_pA"]).min()) > 10e5
    for cyl in ("lift", "tilt"):
        x = run[f"{cyl}_x"].values
        assert 0 < x.min() and x.max() < CYLINDERS[cyl]["stroke"]
    assert float(np.abs(run["azimuth"]).max()) > 0     # the flexible boom bends


# ----------------------------------------------------------------------------- both variants
@pytest.fixture(scope="module")
def digital():
    return hf.compile_model(hf.load_model("loader-digital"))


@pytest.mark.slow
def test_loader_digital_stays_at_rest_for_10_s_with_closed_valves(digital):
    # the model's own initialisation: static equilibrium at the carry position
    rest = hf.simulate(digital, 10.0, 1e-2, variables="outputs")
    assert rest.attrs["init"] == "steady"
    # nothing moves but for the leakage of the closed seats (1e-12 m^2 each) and, on the
    # tilt, of its port relief and refill valves: bound the drift by all of it draining the
    # piston side at its holding pressure
    from hydroflex.machines.loader import CYLINDERS
    par = json.loads(rest.attrs["parameters"])
    for name, cyl in (("lift_x", "lift"), ("tilt_x", "tilt")):
        areas = [v for k, v in par.items() if k.startswith(f"{cyl}_valves.")
                 and k.endswith(".A_leak") and (".PA." in k or ".AT." in k)]
        if cyl == "tilt":
            areas += [par[f"tilt_A_{k}.leak"] * par[f"tilt_A_{k}.A"] for k in ("relief", "refill")]
        dp = float(rest[f"{cyl}_pA"].max())
        q = 0.7 * sum(areas) * np.sqrt(2 * dp / 850.0)
        assert np.ptp(rest[name].values) < 10.0 * q / CYLINDERS[cyl]["A_a"], name
    for name in ("azimuth", "tyre_front", "tyre_rear"):
        assert np.ptp(rest[name].values) < 1e-6, name
    assert float(rest["tyre_front"][0]) < 0 and float(rest["tyre_rear"][0]) < 0
    # the closed chambers hold the load at constant pressure (the leaks change it < 1 %),
    # the piston side above the rod side (the boom pushes the lift cylinder in)
    for name in ("lift_pA", "lift_pB", "tilt_pA", "tilt_pB"):
        assert np.ptp(rest[name].values) < 1e-2 * float(rest[name][0]), name
    assert float(rest["lift_pA"][0]) > float(rest["lift_pB"][0])


@pytest.mark.slow
def test_loader_digital_tilt_path_flow_fills_the_chambers(digital):
    """Opening P-A and B-T of the tilt with the pump at 20 %: the oil through the P-A unit
    equals the swept volume of the tilt and stabilizer piston sides (they share the node),
    apart from the little that compression stores."""
    from hydroflex.machines.loader import CYLINDERS, valve_inputs
    step = ([0, 1, 1, 3, 3, 5], [0, 0, 1, 1, 0, 0])
    inputs = {**valve_inputs("tilt", "PA", step), **valve_inputs("tilt", "BT", step),
              "pump.eps_cmd.u": ([0, 1, 1, 3, 3, 5], [0, 0, 0.2, 0.2, 0, 0])}
    ds = hf.simulate(digital, 5.0, 1e-3, inputs=inputs)
    dt = float(ds.time[1] - ds.time[0])
    q = ds["tilt_valves.PA.meter.q_meas.u"].values
    oil_in = float(np.sum((q[1:] + q[:-1]) / 2) * dt)
    swept = (CYLINDERS["tilt"]["A_a"] * float(ds["tilt_x"][-1] - ds["tilt_x"][0])
             + CYLINDERS["stab"]["A_a"] * float(ds["stab.cyl.x"][-1] - ds["stab.cyl.x"][0]))
    assert oil_in > 1e-4                                  # > 0.1 l went in
    assert swept == pytest.approx(oil_in, rel=0.02)
    for cyl in ("lift", "tilt"):
        x = ds[f"{cyl}_x"].values
        assert 0 < x.min() and x.max() < CYLINDERS[cyl]["stroke"]


@pytest.mark.slow
def test_cli_simulates_the_digital_loader_from_an_input_table(tmp_path):
    import pandas as pd

    from hydroflex.cli import main
    from hydroflex.machines.loader import valve_inputs
    t = [0, 0.2, 0.2, 0.6, 0.6, 1.0]
    table = {"time": t, "pump.eps_cmd.u": [0, 0, 0.2, 0.2, 0, 0]}
    table.update(valve_inputs("tilt", "PA", [0, 0, 1, 1, 0, 0]))
    table.update(valve_inputs("tilt", "BT", [0, 0, 1, 1, 0, 0]))
    pd.DataFrame(table).to_csv(tmp_path / "in.csv", index=False)
    out = tmp_path / "run.csv"
    assert main(["simulate", "loader-digital", "--input", str(tmp_path / "in.csv"),
                 "--t-end", "1", "--dt", "0.01", "--out", str(out)]) == 0
    run = pd.read_csv(out)
    assert run["tilt_x"].iloc[-1] - run["tilt_x"].iloc[0] > 1e-3     # the tilt extended
    # an input path that the model does not have is named in the error
    pd.DataFrame({"time": [0, 1], "tilt_valve.cmd.u": [0, 0]}).to_csv(tmp_path / "bad.csv",
                                                                      index=False)
    assert main(["simulate", "loader-digital", "--input", str(tmp_path / "bad.csv"),
                 "--t-end", "1", "--out", str(out)]) == 2


@pytest.mark.slow
def test_each_parallel_pair_has_twice_one_cylinders_friction():
    """Raw outputs of a tilt and a lift step (loader-prop, 0.2 for 1 s): the friction force
    F_f of each pair-as-one-cylinder (lift, tilt, stabilizer) equals twice eq. (4.5) of ONE cylinder of
    Table 4.4 at the same rod velocity (the pair's two rods move together): the values below
    are the thesis's table, typed in here, not read from the loader's parameter set."""
    from hydroflex.experiments import plant
    table_4_4 = {"lift": (1500, 1000, 1500, 0.015), "tilt": (1500, 1000, 1500, 0.030),
                 "stab": (1500, 1000, 1500, 0.030)}                # F_s, F_c, k_v, v_s

    def one_cylinder(v, Fs, Fc, kv, vs, k_tanh=4000.0, i=2):
        return (Fc + (Fs - Fc) * np.exp(-(np.abs(v) / vs) ** i)) * np.tanh(k_tanh * v) + kv * v

    ds = hf.simulate(plant("loader-prop"), 3.0, 1e-3,
                     inputs={"tilt_valve.cmd.u": ([0, 1, 1, 2, 2, 3], [0, 0, 0.2, 0.2, 0, 0]),
                             "lift_valve.cmd.u": ([0, 1, 1, 2, 2, 3], [0, 0, 0.2, 0.2, 0, 0]),
                             **dict.fromkeys(("tip_load.m_add.u", "tip_load.f_x.u",
                                              "tip_load.f_y.u"), 0.0)})
    for cyl, law in table_4_4.items():
        v, F = ds[f"{cyl}.cyl.v"].values, ds[f"{cyl}.cyl.F_f"].values
        assert np.abs(v).max() > 1e-2, cyl                     # past the Stribeck velocity
        assert F == pytest.approx(2 * one_cylinder(v, *law), rel=1e-9, abs=1e-6), cyl
