"""Co-simulation master (hydroflex.fmi.cosim): third-party Dymola FMUs against an independent
reference, a hydroflex plant/controller split against the monolithic simulation, clean errors."""

import numpy as np
import pytest
from fmpy import read_model_description
from scipy.integrate import solve_ivp

import hydroflex as hf
from hydroflex.components import Damper, Fixed, Gain, Mass, Spring
from hydroflex.components.translational import Force, SpeedSensor
from hydroflex.core import ModelError
from hydroflex.fmi import cosimulate, export_model, read_table
from thirdparty import THIRDPARTY, needs_thirdparty

LOOP = [("Controller.y", "Drivetrain.tau"), ("Drivetrain.w", "Controller.u_m")]

# ------------------------------------------------------------------ third-party (Dymola) FMUs


def _start(fmu, name):
    return float(next(v.start for v in read_model_description(str(THIRDPARTY / fmu)).modelVariables
                      if v.name == name))


def drivetrain_reference(t_ref, w_ref, grid):
    """The closed loop written again from the FMUs' modelDescription (parameters read from it):

    Controller = Modelica LimPID as PI (wp = 1, no D, no feed-forward): u = k (u_s - u_m + I),
    y = clamp(u, -yMax, yMax), der(I) = (u_s - u_m + (y - u)/(k Ni)) / Ti  (anti-windup).
    Drivetrain: tau drives inertia1 (J1), a spring-damper (c, d) couples inertia2 (J2), on which
    the constant load torque acts in +w; its output w is inertia1.w (its ModelStructure says so).
    Integrated by LSODA at rtol 1e-9 with u_s interpolated linearly from the table.
    """
    J1, J2 = _start("Drivetrain.fmu", "inertia1.J"), _start("Drivetrain.fmu", "inertia2.J")
    c, d = _start("Drivetrain.fmu", "spring.c"), _start("Drivetrain.fmu", "spring.d")
    tau_load = _start("Drivetrain.fmu", "loadTorque.tau_constant")
    k, Ti, Ni, y_max = (_start("Controller.fmu", f"PI.{n}") for n in ("k", "Ti", "Ni", "yMax"))

    def control(us, um, I):
        u = k * (us - um + I)
        return u, np.clip(u, -y_max, y_max)

    def rhs(t, s):
        w1, phi_rel, w_rel, I = s
        us = np.interp(t, t_ref, w_ref)
        u, y = control(us, w1, I)
        tau_s = c * phi_rel + d * w_rel
        dw1 = (y + tau_s) / J1
        return [dw1, w_rel, (tau_load - tau_s) / J2 - dw1, (us - w1 + (y - u) / (k * Ni)) / Ti]

    sol = solve_ivp(rhs, (grid[0], grid[-1]), [0, 0, 0, 0], "LSODA", t_eval=grid, rtol=1e-9, atol=1e-10,
                    max_step=1e-3)
    return sol.y[0], control(np.interp(grid, t_ref, w_ref), sol.y[0], sol.y[3])[1], dict(
        J=J1 + J2, tau_load=tau_load, y_max=y_max)


@pytest.fixture(scope="module")
def drivetrain(thirdparty_fmus):
    table = read_table(THIRDPARTY / "ControlledDrivetrain_in.csv")
    grid = np.round(np.arange(0, 6.0 + 5e-4, 1e-3), 9)
    return table, grid, drivetrain_reference(*table["w_ref"], grid)


def _run_drivetrain(table, method, h=1e-3):
    fmus = {"Drivetrain": THIRDPARTY / "Drivetrain.fmu", "Controller": THIRDPARTY / "Controller.fmu"}
    return cosimulate(fmus, LOOP, t_end=6.0, step=h, inputs={"Controller.u_s": table["w_ref"]}, method=method)


@needs_thirdparty
@pytest.mark.parametrize("method, tol", [("gauss-seidel", 2e-3), ("jacobi", 3e-3)])
def test_thirdparty_drivetrain_follows_setpoint(drivetrain, method, tol):
    """w_ref: 0 until 0.5 s, ramp to 1 rad/s at 1.5 s, hold to 2 s, ramp to 0 at 3 s, then 0.

    Expected from the physics (J = J1 + J2 = 3 kg m^2, load torque +10 N m, |tau| <= yMax = 12 N m):
    at a constant set-point the PI (integral action) holds w = w_ref with tau = -10 N m; the
    ramp-up needs -10 + 3*1 = -7 N m (tracked); the ramp-down would need -13 N m, so the
    controller saturates at -12 N m and w falls at only (12 - 10)/3 = 2/3 rad/s^2, reaching 0
    near 3.5 s; after that it settles on 0.
    """
    table, grid, (w_ref_model, y_ref_model, phys) = drivetrain
    ds = _run_drivetrain(table, method)
    t, w, y = ds.time.values, ds["Drivetrain.w"].values, ds["Controller.y"].values
    assert np.allclose(t, grid)
    assert np.array_equal(ds["Drivetrain.tau"].values, y)      # the connection carries the output
    # 1) the independent reference: first-order in the 1 ms step (0.1 ms gives 1.3e-4 rad/s)
    assert np.max(np.abs(w - w_ref_model)) < tol
    # 2) the set-point is followed: w_ref = 1 held on [1.5, 2] s, 0 after 3 s
    level1, level0 = (t >= 1.8) & (t <= 2.0), t >= 4.5
    assert np.max(np.abs(w[level1] - 1.0)) < 2e-3
    assert np.max(np.abs(w[level0])) < 1e-3
    assert np.max(np.abs(y[level0] + phys["tau_load"])) < 0.05     # holding torque = -load torque
    ramp_up = (t >= 1.0) & (t <= 1.5)    # the PI tracks the ramp (1e-3 of it is the 1 ms hold of u_s)
    assert np.max(np.abs(w[ramp_up] - np.interp(t[ramp_up], *table["w_ref"]))) < 2e-3
    # 3) the saturated ramp-down: y = -yMax and dw/dt = -(yMax - load)/J
    sat = (t >= 2.2) & (t <= 3.3)
    assert np.all(y[sat] == -phys["y_max"])
    slope = np.polyfit(t[sat], w[sat], 1)[0]
    assert slope == pytest.approx(-(phys["y_max"] - phys["tau_load"]) / phys["J"], rel=1e-3)


@needs_thirdparty
@pytest.mark.slow
def test_thirdparty_converges_first_order_in_the_step(drivetrain):
    table, grid, (w_model, _, _) = drivetrain
    err = {}
    for h in (2e-3, 1e-3):
        ds = _run_drivetrain(table, "gauss-seidel", h)
        err[h] = np.max(np.abs(ds["Drivetrain.w"].interp(time=grid).values - w_model))
    assert 1.5 < err[2e-3] / err[1e-3] < 2.5, err


# ------------------------------------------------------------------ hydroflex plant + controller FMUs

M, C, D_P, D_C, X0, F_DIST, T_DIST = 10.0, 1e4, 5.0, 100.0, 0.05, 200.0, 0.2


def plant(closed=False):
    """Mass on a spring, lightly damped; an actuator force and a disturbance force (inputs).
    closed=True adds the controller (Gain -D_C on the measured velocity) inside: the monolithic loop."""
    s = hf.System("loop" if closed else "plant")
    s.add(mass=Mass(m=M, start={"s": X0}), spring=Spring(c=C), damper=Damper(d=D_P), ground=Fixed(),
          act=Force(), dist=Force(), sensor=SpeedSensor())
    s.connect(s.ground.flange, s.spring.flange_a, s.damper.flange_a)
    s.connect(s.spring.flange_b, s.damper.flange_b, s.mass.flange, s.act.flange, s.dist.flange, s.sensor.flange)
    s.output("x", s.mass.s, "m", "position")
    s.output("v", s.sensor.v.u, "m/s", "measured velocity")
    if closed:
        s.add(gain=Gain(k=-D_C))
        s.connect(s.sensor.v, s.gain.u)
        s.connect(s.gain.y, s.act.f)
    return s


def controller():
    """Active damping: y = -D_C * u (a hydroflex model with one RealInput and one RealOutput)."""
    s = hf.System("damping")
    s.add(gain=Gain(k=-D_C))
    s.output("y", s.gain.y.u, "N", "actuator force command")
    return s


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    root = tmp_path_factory.mktemp("split")
    fmus = {"Plant": export_model(plant(), root / "plant.fmu", "2.0", "cs"),
            "Ctl": export_model(controller(), root / "ctl.fmu", "3.0", "cs")}
    mono = hf.simulate(plant(closed=True), 1.0, 1e-3, rtol=1e-10, atol=1e-10,
                       inputs={"dist.f.u": {"t": [0.0, T_DIST], "v": [0.0, F_DIST], "hold": True}})
    return fmus, mono


def _run_split(fmus, h, method="gauss-seidel"):
    return cosimulate(fmus, [("Plant.v", "Ctl.gain.u.u"), ("Ctl.y", "Plant.act.f.u")], t_end=1.0, step=h,
                      method=method, inputs={"Plant.dist.f.u": ([0, T_DIST, T_DIST, 1.0], [0, 0, F_DIST, F_DIST])})


def test_split_loop_reproduces_the_monolithic_simulation(split):
    """Plant (FMI 2.0 CS) + controller (FMI 3.0 CS) in the master against the monolithic loop.

    The master holds the feedback force -D_C*v(t_k) over each step, where the monolithic loop
    applies -D_C*v(t): a feedback delayed by h/2 on average, so the co-simulation converges to
    the monolithic result at first order in h. Gauss-Seidel with the plant first adds nothing to
    that; Jacobi (the controller steps from v(t_k - h)) delays by 3h/2, three times the error.
    At h = 0.1 ms the deviation is below 1e-3 of the range (measured 4.4e-4, v).
    """
    fmus, mono = split
    dev = {}
    for h in (1e-3, 1e-4):
        ds = _run_split(fmus, h)
        ref = mono.interp(time=ds.time.values)
        dev[h] = max(float(np.max(np.abs(ds[f"Plant.{n}"].values - ref[n].values)) / np.ptp(ref[n].values))
                     for n in ("x", "v"))
        assert np.allclose(ds["Plant.act.f.u"], -D_C * ds["Plant.v"], rtol=0, atol=1e-12)
    assert dev[1e-4] < 1e-3, dev
    assert 5 < dev[1e-3] / dev[1e-4] < 20, dev          # first order: the step is the only error
    jacobi = _run_split(fmus, 1e-3, "jacobi")
    ref = mono.interp(time=jacobi.time.values)
    dev_j = max(float(np.max(np.abs(jacobi[f"Plant.{n}"].values - ref[n].values)) / np.ptp(ref[n].values))
                for n in ("x", "v"))
    assert 2.5 < dev_j / dev[1e-3] < 3.5, (dev, dev_j)


def test_errors_name_the_fmu_and_variable(split):
    fmus, _ = split
    with pytest.raises(ModelError, match=r"FMU 'Ctl' has no variable 'gain\.uu'.*gain\.u\.u"):
        cosimulate(fmus, [("Plant.v", "Ctl.gain.uu")], t_end=0.01)
    with pytest.raises(ModelError, match="no FMU 'Plnt'"):
        cosimulate(fmus, [("Plnt.v", "Ctl.gain.u.u")], t_end=0.01)
    with pytest.raises(ModelError, match=r"Plant\.v is not an input"):
        cosimulate(fmus, [("Ctl.y", "Plant.v")], t_end=0.01)
    with pytest.raises(ModelError, match="already driven"):
        cosimulate(fmus, [("Ctl.y", "Plant.act.f.u")], inputs={"Plant.act.f.u": 1.0}, t_end=0.01)
    with pytest.raises(ModelError, match="whole number"):
        cosimulate(fmus, [], t_end=0.0105, step=1e-3)
    with pytest.raises(ModelError, match="method"):
        cosimulate(fmus, [], t_end=0.01, method="newton")
