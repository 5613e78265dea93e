"""Independent implementations of the ``rig`` model, written by hand from its specification.

They share no code with hydroflex's components or compiler, so tests and benchmarks can compare
against them: a plain numpy right-hand side for ``scipy.integrate.solve_ivp`` and a hand-written
CasADi CVODES integrator of the same three equations.

States (x [m], v [m/s], p [Pa]); chamber B is vented to the atmosphere.
"""
from __future__ import annotations

import math

import numpy as np

RIG = dict(ps=100e5, Cd=0.7, A0=1e-5, rho=850.0, dp_t=1e5, A=2e-3, V0=1e-4, Vh=5e-5,
           Bo=1.5e9, Bh=5e8, alpha=1e-3, p_atm=1.01325e5, m=500.0, g=9.81, c=1e5, x_spring=0.1,
           d=2000.0, Fs=1500.0, Fc=1000.0, vs=0.015, kv=1500.0, k_tanh=4000.0, i=2.0)
RIG_START = (0.1, 0.0, 30e5)


def rig_rhs_numpy(prm=RIG):
    """f(t, y) for solve_ivp; y = (x, v, p)."""
    P = dict(prm)
    k_orifice = P["Cd"] * P["A0"] * math.sqrt(2 / P["rho"])

    def f(t, y):
        x, v, p = y
        V = P["A"] * x + P["Vh"] + P["V0"]
        B = V * P["Bo"] * P["Bh"] / (V * P["Bh"] + P["Vh"] * P["Bo"])
        B = B * p * abs(p) / (p * p + P["alpha"] * P["p_atm"] * B)
        dp = P["ps"] - p
        q = k_orifice * dp / (dp * dp + P["dp_t"] ** 2) ** 0.25
        Ff = (P["Fc"] + (P["Fs"] - P["Fc"]) * math.exp(-abs(v / P["vs"]) ** P["i"])) \
            * math.tanh(P["k_tanh"] * v) + P["kv"] * v
        F = (p - P["p_atm"]) * P["A"] - Ff - P["m"] * P["g"] - P["c"] * (x - P["x_spring"]) \
            - P["d"] * v
        return np.array([v, F / P["m"], B / V * (q - P["A"] * v)])
    return f


def rig_scipy(t_end=10.0, dt=1e-3, method="BDF", rtol=1e-8, atol=None, prm=RIG):
    """Solve the rig with scipy; returns (t, Y[3, n])."""
    from scipy.integrate import solve_ivp
    t = np.linspace(0.0, t_end, int(round(t_end / dt)) + 1)
    atol = atol if atol is not None else np.array([1e-9, 1e-9, 1e-2]) * (rtol / 1e-8)
    sol = solve_ivp(rig_rhs_numpy(prm), (0.0, t_end), RIG_START, method=method, t_eval=t,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"scipy {method} failed: {sol.message}")
    return sol.t, sol.y


def rig_casadi_integrator(t_end=10.0, dt=1e-3, rtol=1e-6, atol=1e-6, prm=RIG):
    """A hand-written CasADi CVODES integrator of the rig over the output grid.

    States are scaled as hydroflex scales them (x/0.1 m, v/0.1 m/s, p/1e6 Pa: the nominal
    values of lengths, speeds and pressures) so the same rtol/atol mean the same error test
    on the physical states; call the result with x0 = RIG_START / scale.  (Until the
    rig's overhead work the pressure was scaled by 3e6 here while hydroflex's cylinder pressure has
    nominal 1e6: the hand-written call ran a 3x looser absolute tolerance on p, 244 steps
    and 54 linear-solver setups against 258 and 59 at the same tolerance.)
    """
    import casadi as ca
    P = prm
    s = ca.SX.sym("s", 3)
    scale = np.array([0.1, 0.1, 1e6])
    x, v, p = s[0] * scale[0], s[1] * scale[1], s[2] * scale[2]
    V = P["A"] * x + P["Vh"] + P["V0"]
    B = V * P["Bo"] * P["Bh"] / (V * P["Bh"] + P["Vh"] * P["Bo"])
    B = B * p * ca.fabs(p) / (p * p + P["alpha"] * P["p_atm"] * B)
    dp = P["ps"] - p
    q = P["Cd"] * P["A0"] * math.sqrt(2 / P["rho"]) * dp / (dp * dp + P["dp_t"] ** 2) ** 0.25
    Ff = (P["Fc"] + (P["Fs"] - P["Fc"]) * ca.exp(-(v * v / P["vs"] ** 2) ** (P["i"] / 2))) \
        * ca.tanh(P["k_tanh"] * v) + P["kv"] * v
    F = (p - P["p_atm"]) * P["A"] - Ff - P["m"] * P["g"] - P["c"] * (x - P["x_spring"]) \
        - P["d"] * v
    ode = ca.vertcat(v, F / P["m"], B / V * (q - P["A"] * v)) / scale
    grid = [dt * k for k in range(1, int(round(t_end / dt)) + 1)]
    F_int = ca.integrator("rig_hand", "cvodes", {"x": s, "ode": ode}, 0.0, grid,
                          {"abstol": atol, "reltol": rtol, "max_num_steps": 200000})
    return F_int, scale


def rig_casadi_run(F, scale):
    """The whole hand-written call of :func:`rig_casadi_integrator` ``F``: the rig from
    RIG_START, its states (x, v, p) unscaled as a numpy array (3, n + 1) at t = 0 and at every
    output point, as :func:`hydroflex.simulate` gives its outputs.

    Through CasADi's buffer interface, the fastest way a hand-written call gets numpy arrays
    (``F(x0=...)["xf"].full()`` converts through a DM, which for 30 000 values costs about as
    much as the integration itself)."""
    buf, run = F.buffer()
    args = [np.array(RIG_START) / scale] + [np.zeros(F.nnz_in(i)) for i in range(1, F.n_in())]
    outs = [np.empty((F.size1_out(i), F.size2_out(i)), order="F") for i in range(F.n_out())]
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o.ravel(order="K")))
    run()
    Y = np.empty((3, outs[0].shape[1] + 1))
    Y[:, 0] = RIG_START
    Y[:, 1:] = outs[0] * scale[:, None]
    return Y
