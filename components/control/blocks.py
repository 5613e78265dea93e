"""Discrete-time control blocks for :class:`hydroflex.discrete.Controller` (thesis ch. 6).

Every block runs at the controller's sample time ``Ts`` [s]; its numeric arguments become
tunable parameters ``"<block>.<name>"`` (change them per run with ``controller_params``).
Filters take ``init="steady"`` (start in equilibrium with the first input, as the plant
starts in static equilibrium) or a number (the initial state, as Simulink's "initial
condition"). Signals are CasADi SX expressions: write sums, products and comparisons
(``a > b`` is 0/1) directly; ``ca.if_else``, ``ca.logic_and``/``logic_or``/``logic_not``
for logic.

Continuous transfer functions are discretised like MATLAB's ``c2d``: :func:`c2d` (num/den)
and :func:`c2d_ss` (state space), methods ``"zoh"`` and ``"tustin"``; :class:`TransferFunction`
is the block.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.linalg import expm

from hydroflex.core import ModelError
from hydroflex.controller import Block

__all__ = ["Gain", "Sum", "Saturation", "RateLimiter", "UnitDelay", "LowPass", "HighPass",
           "LoadPressure", "GMA", "PID", "CommandShaper", "OnDelay", "OffDelay", "Hysteresis",
           "StateMachine", "TransferFunction", "c2d", "c2d_ss", "tf2ss"]


def _clip(u, lo, hi):
    return ca.fmin(ca.fmax(u, lo), hi)


# ----------------------------------------------------------------------------- static blocks
class Gain(Block):
    """y = k*u."""

    def __init__(self, k=1.0):
        self.k = k

    def build(self, b, u):
        return b.param("k", self.k, doc="gain") * u


class Sum(Block):
    """y = sum of signs[i]*u[i], e.g. ``Sum("+-")`` is u0 - u1."""

    def __init__(self, signs="++"):
        if not signs or set(signs) - {"+", "-"}:
            raise ModelError(f"Sum: signs must be a string of + and -, not {signs!r}")
        self.signs = signs

    def build(self, b, *u):
        if len(u) != len(self.signs):
            raise ModelError(f"Sum({self.signs!r}) needs {len(self.signs)} inputs, got {len(u)}")
        return sum((v if s == "+" else -v) for s, v in zip(self.signs, u))


class Saturation(Block):
    """y = min(max(u, lo), hi)."""

    def __init__(self, lo=-1.0, hi=1.0):
        if lo > hi:
            raise ModelError(f"Saturation: lo = {lo} > hi = {hi}")
        self.lo, self.hi = lo, hi

    def build(self, b, u):
        return _clip(u, b.param("lo", self.lo, doc="lower limit"),
                     b.param("hi", self.hi, doc="upper limit"))


class LoadPressure(Block):
    """Cylinder load pressure, eq. (6.1): P_L = 2*(p_A - lam*p_B)/(1 + lam) [Pa],
    lam = A_B/A_A.  Inputs: p_A, p_B [Pa]."""

    unit = "Pa"

    def __init__(self, lam=0.5):
        self.lam = lam

    def build(self, b, pA, pB):
        lam = b.param("lam", self.lam, doc="area ratio A_B/A_A", min=0)
        return 2 * (pA - lam * pB) / (1 + lam)


# ----------------------------------------------------------------------------- dynamic blocks
class UnitDelay(Block):
    """y(k) = u(k-1), y(0) = x0."""

    def __init__(self, x0=0.0):
        self.x0 = x0

    def build(self, b, u):
        x = b.state("x", self.x0, doc="previous input")
        b.update(x, u)
        return x


class RateLimiter(Block):
    """y(k) = y(k-1) + clip(u(k) - y(k-1), -falling*Ts, rising*Ts); rates in units/s."""

    def __init__(self, rising=1.0, falling=None, init="steady"):
        self.rising, self.falling, self.init = rising, rising if falling is None else falling, \
            self._init(init)

    def build(self, b, u):
        up = b.param("rising", self.rising, doc="rising rate limit [1/s]", min=0)
        down = b.param("falling", self.falling, doc="falling rate limit [1/s]", min=0)
        steady = u if self.init == "steady" else None
        x = b.state("y", 0.0 if steady is not None else self.init, steady=steady)
        y = x + _clip(u - x, -down * b.Ts, up * b.Ts)
        b.update(x, y)
        return y


def _first_order(b, u, tau, method, init, name="x"):
    """Low-pass 1/(tau*s + 1) discretised: returns (low-passed y, state)."""
    Ts = b.Ts
    steady = u if init == "steady" else None
    x = b.state(name, 0.0 if steady is not None else init, steady=steady)
    if method == "zoh":                  # exact for an input held over the sample
        a = ca.exp(-Ts / tau)
        y, nxt = x, a * x + (1 - a) * u
    elif method == "tustin":             # scipy/MATLAB bilinear state-space realisation
        d = 2 * tau + Ts
        y = (2 * tau / d) * x + (Ts / d) * u
        nxt = ((2 * tau - Ts) / d) * x + (2 * Ts / d) * u
    elif method == "euler":              # backward Euler, y(k) = (tau*y(k-1) + Ts*u(k))/(tau + Ts)
        y = (tau * x + Ts * u) / (tau + Ts)
        nxt = y
    else:
        raise ModelError(f"method must be 'zoh', 'tustin' or 'euler', not {method!r}")
    b.update(x, nxt)
    return y


class LowPass(Block):
    """First-order low-pass 1/(tau*s + 1), tau [s]; method "zoh", "tustin" or "euler"."""

    def __init__(self, tau=0.1, method="tustin", init="steady"):
        self.tau, self.method, self.init = tau, method, self._init(init)

    def build(self, b, u):
        tau = b.param("tau", self.tau, unit="s", doc="time constant", min=1e-12)
        return _first_order(b, u, tau, self.method, self.init)


class HighPass(Block):
    """High-pass against the static load, eq. (6.2): tau*s/(tau*s + 1), tau = 0.17 s.

    Realised as u - LowPass(u), which is exactly the ZOH/Tustin discretisation of eq. (6.2);
    with ``init="steady"`` a constant first input (the static load) gives y = 0."""

    def __init__(self, tau=0.17, method="tustin", init="steady"):
        self.tau, self.method, self.init = tau, method, self._init(init)

    def build(self, b, u):
        tau = b.param("tau", self.tau, unit="s", doc="time constant", min=1e-12)
        return u - _first_order(b, u, tau, self.method, self.init)


class GMA(Block):
    """Geometric moving average, eq. (6.4): y(k) = (1 - a)*y(k-1) + a*u(k), a = 0.04."""

    def __init__(self, a=0.04, init="steady"):
        self.a, self.init = a, self._init(init)

    def build(self, b, u):
        a = b.param("a", self.a, doc="filter parameter alpha_gma", min=0, max=1)
        steady = u if self.init == "steady" else None
        x = b.state("y", 0.0 if steady is not None else self.init, steady=steady)
        y = (1 - a) * x + a * u
        b.update(x, y)
        return y


class PID(Block):
    """Discrete PID on the error e, output limited to [lo, hi]:

    u = kp*e + I + D,  I(k+1) = I(k) + ki*Ts*e(k) (+ anti-windup),
    D(k) = (Tf*D(k-1) + kd*(e(k) - e(k-1)))/(Tf + Ts)  (filtered derivative, backward Euler).

    ``antiwindup``: "clamp" (the integrator holds while the output saturates and e pushes
    further), "backcalc" (I(k+1) += kb*Ts*(u_sat - u)), or None. The derivative starts without
    a kick (e(-1) = e(0)). Records ``<name>.I``, ``<name>.D`` and the unsaturated ``<name>.u``.
    """

    def __init__(self, kp=1.0, ki=0.0, kd=0.0, Tf=0.01, lo=-np.inf, hi=np.inf,
                 antiwindup="clamp", kb=1.0, I0=0.0):
        if antiwindup not in ("clamp", "backcalc", None):
            raise ModelError(f"PID: antiwindup must be 'clamp', 'backcalc' or None, not {antiwindup!r}")
        self.kp, self.ki, self.kd, self.Tf, self.lo, self.hi = kp, ki, kd, Tf, lo, hi
        self.antiwindup, self.kb, self.I0 = antiwindup, kb, I0

    def build(self, b, e):
        kp, ki, kd = (b.param(n, getattr(self, n), doc=d) for n, d in
                      (("kp", "proportional gain"), ("ki", "integral gain [1/s]"),
                       ("kd", "derivative gain [s]")))
        Tf = b.param("Tf", self.Tf, unit="s", doc="derivative filter time constant", min=0)
        lo, hi = b.param("lo", self.lo, doc="output lower limit"), b.param("hi", self.hi,
                                                                          doc="output upper limit")
        I = b.state("I", self.I0, doc="integral term")
        e_prev = b.state("e_prev", 0.0, steady=e, doc="previous error")
        D_prev = b.state("D", 0.0, doc="derivative term")
        D = (Tf * D_prev + kd * (e - e_prev)) / (Tf + b.Ts)
        u = kp * e + I + D
        y = _clip(u, lo, hi)
        dI = ki * b.Ts * e
        if self.antiwindup == "clamp":
            pushing = ca.logic_or(ca.logic_and(u > hi, e > 0), ca.logic_and(u < lo, e < 0))
            dI = ca.if_else(pushing, 0, dI)
        elif self.antiwindup == "backcalc":
            dI = dI + b.param("kb", self.kb, doc="back-calculation gain [1/s]") * b.Ts * (y - u)
        b.update(I, I + dI)
        b.update(e_prev, e)
        b.update(D_prev, D)
        b.signal("I", I)
        b.signal("D", D)
        b.signal("u", u, doc="unsaturated output")
        return y


class CommandShaper(Block):
    """Command-shaping reference generator of fig. 6.1: x_ref follows the reference x_r
    (limited to [lo, hi]) as a critically damped second-order filter of bandwidth w_c [rad/s],

    v_ref = clip(w_c/2*(r - x), +-v_max),  a = clip(2*w_c*(v_ref - v), +-a_max),
    der(v) = a, der(x) = v  (linear: x'' = w_c^2*(r - x) - 2*w_c*x'),

    with v_ref also kept below sqrt(2*a_max*|r - x|) so that braking within a_max never
    overshoots the target. Integrated with ``substeps`` steps per
    sample (Heun's method; the limits hold exactly). ``v_max``/``a_max`` None: no limit. Records ``<name>.v`` and ``<name>.a``."""

    def __init__(self, w_c=10.0, v_max=None, a_max=None, lo=-1.0, hi=1.0, substeps=10,
                 init="steady"):
        self.w_c, self.v_max, self.a_max, self.lo, self.hi = w_c, v_max, a_max, lo, hi
        self.substeps, self.init = int(substeps), self._init(init)

    def build(self, b, u):
        w = b.param("w_c", self.w_c, unit="rad/s", doc="bandwidth", min=0)
        r = _clip(u, b.param("lo", self.lo, doc="position lower limit"),
                  b.param("hi", self.hi, doc="position upper limit"))
        vmax = None if self.v_max is None else b.param("v_max", self.v_max, doc="velocity limit [1/s]", min=0)
        amax = None if self.a_max is None else b.param("a_max", self.a_max, doc="acceleration limit [1/s^2]", min=0)
        steady = r if self.init == "steady" else None
        x0 = b.state("x", 0.0 if steady is not None else self.init, steady=steady)
        v0 = b.state("v", 0.0)
        def accel(x, v):
            e = r - x
            v_ref = w / 2 * e
            if vmax is not None:
                v_ref = _clip(v_ref, -vmax, vmax)
            if amax is not None:
                brake = ca.sqrt(2 * amax * ca.fabs(e))
                v_ref = _clip(v_ref, -brake, brake)
            a = 2 * w * (v_ref - v)
            return a if amax is None else _clip(a, -amax, amax)

        x, v, h = x0, v0, b.Ts / self.substeps
        for _ in range(self.substeps):      # Heun (explicit trapezoidal) steps
            a1 = accel(x, v)
            a2 = accel(x + h * v, v + h * a1)
            x, v, a = x + h * (2 * v + h * a1) / 2, v + h * (a1 + a2) / 2, (a1 + a2) / 2
        b.update(x0, x)
        b.update(v0, v)
        b.signal("v", v)
        b.signal("a", a)
        return x


# ----------------------------------------------------------------------------- logic
class OnDelay(Block):
    """y = 1 once u (> 0.5) has been true for T [s] (counted in samples), else 0."""

    def __init__(self, T=0.1):
        self.T = T

    def build(self, b, u):
        T = b.param("T", self.T, unit="s", doc="delay", min=0)
        n = b.state("n", -1.0, doc="samples since u became true (-1: false)")
        on = u > 0.5
        n_now = ca.if_else(on, n + 1, -1)
        b.update(n, n_now)
        return ca.logic_and(on, n_now * b.Ts >= T - 1e-9 * b.Ts)


class OffDelay(Block):
    """y = 1 while u (> 0.5) is true and for T [s] after it falls: the 0.1 s valve-close
    delay and the 0.3 s vibration-detection hold of ch. 6.2."""

    def __init__(self, T=0.1):
        self.T = T

    def build(self, b, u):
        T = b.param("T", self.T, unit="s", doc="hold time", min=0)
        n = b.state("n", 1e9, doc="samples since u fell")
        on = u > 0.5
        n_now = ca.if_else(on, -1, n + 1)          # 0 at the first false sample
        b.update(n, n_now)
        return ca.logic_or(on, (n_now + 1) * b.Ts < T + 1e-9 * b.Ts) * 1


class Hysteresis(Block):
    """Comparator with hysteresis: y switches to 1 when u > on, to 0 when u < off."""

    def __init__(self, on=1.0, off=0.0, y0=0.0):
        if off > on:
            raise ModelError(f"Hysteresis: off = {off} must not exceed on = {on}")
        self.on, self.off, self.y0 = on, off, y0

    def build(self, b, u):
        on, off = b.param("on", self.on, doc="switch-on level"), b.param("off", self.off,
                                                                          doc="switch-off level")
        y_prev = b.state("y", self.y0)
        y = ca.if_else(u > on, 1, ca.if_else(u < off, 0, y_prev))
        b.update(y_prev, y)
        return y


class StateMachine(Block):
    """A finite state machine (valve logic), evaluated once per sample:

    from the state of the previous sample, the first transition in list order whose guard is
    true is taken (at most one per sample); outputs are those of the resulting state.

    ``states``: names; ``transitions``: ``[(from, to, guard)]`` with guard an SX expression
    (true if > 0.5) or a callable ``guard(sm)`` of the machine view: ``sm.elapsed`` (time in
    the current state including this sample [s]), ``sm.after(T)``, ``sm.is_in(name)``;
    ``outputs``: ``{name: {state: value}}`` (0 in unlisted states). Returns ``{"state":
    index, **outputs}`` (recorded as ``<name>.state``, ``<name>.<output>``).
    """

    def __init__(self, states, initial, transitions, outputs=None):
        self.states = list(states)
        if len(set(self.states)) != len(self.states):
            raise ModelError("StateMachine: state names must be unique")
        self.initial = self._index(initial)
        self.transitions = [(self._index(a), self._index(c), g) for a, c, g in transitions]
        self.outputs = dict(outputs or {})
        for name, vals in self.outputs.items():
            for s in vals:
                self._index(s)

    def _index(self, name):
        if name not in self.states:
            raise ModelError(f"StateMachine: unknown state {name!r} (states: {self.states})")
        return self.states.index(name)

    def build(self, b, *u):
        s = b.state("s", float(self.initial), doc="state index of the previous sample")
        n = b.state("n", 0.0, doc="samples spent in the state before this one")
        view = _MachineView(self, s, n, b.Ts)
        new = s
        # reverse order: the first listed transition wins
        for a, c, g in reversed(self.transitions):
            guard = g(view) if callable(g) else g
            new = ca.if_else(ca.logic_and(s == a, guard > 0.5), c, new)
        b.update(s, new)
        b.update(n, ca.if_else(new == s, n + 1, 0))
        out = {"state": new}
        for name, vals in self.outputs.items():
            expr = ca.SX(0)
            for st, v in vals.items():
                expr = ca.if_else(new == self._index(st), v, expr)
            out[name] = expr
        return out


class _MachineView:
    def __init__(self, sm, s, n, Ts):
        self.sm, self.s, self.Ts = sm, s, Ts
        self.elapsed = (n + 1) * Ts

    def after(self, T):
        """1 when the machine has been in its state for at least T [s]."""
        return self.elapsed >= T - 1e-9 * self.Ts

    def is_in(self, name):
        return self.s == self.sm._index(name)


# ----------------------------------------------------------------------------- c2d
def _poly(v, name):
    v = np.atleast_1d(np.asarray(v, float))
    nz = np.flatnonzero(v)
    if v.ndim != 1 or nz.size == 0:
        raise ModelError(f"{name}: expected a non-zero coefficient list (highest power first)")
    return v[nz[0]:]


def tf2ss(num, den):
    """Controllable canonical realisation (A, B, C, D) of a proper SISO num(s)/den(s)."""
    num, den = _poly(num, "num"), _poly(den, "den")
    if num.size > den.size:
        raise ModelError("tf2ss: the transfer function is not proper (deg num > deg den)")
    num, den = num / den[0], den / den[0]
    n = den.size - 1
    num = np.r_[np.zeros(n + 1 - num.size), num]
    D = num[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[D]])
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (num[1:] - D * den[1:])[None, :]
    return A, B, C, np.array([[D]])


def c2d_ss(A, B, C, D, Ts, method="zoh"):
    """Discretise a continuous state space like MATLAB ``c2d``: "zoh" (exact for held
    inputs, via the matrix exponential of [[A, B], [0, 0]]*Ts) or "tustin" (bilinear)."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    n = A.shape[0]
    if method == "zoh":
        M = np.zeros((n + B.shape[1], n + B.shape[1]))
        M[:n, :n], M[:n, n:] = A, B
        E = expm(M * Ts)
        return E[:n, :n], E[:n, n:], C, D
    if method == "tustin":
        I = np.eye(n)
        ima = I - A * Ts / 2
        Ad = np.linalg.solve(ima, I + A * Ts / 2)
        Bd = np.linalg.solve(ima, B * Ts)
        Cd = np.linalg.solve(ima.T, C.T).T
        return Ad, Bd, Cd, D + C @ Bd / 2
    raise ModelError(f"c2d: method must be 'zoh' or 'tustin', not {method!r}")


def c2d(num, den, Ts, method="zoh"):
    """Discretise num(s)/den(s) (highest power first) at Ts [s] like MATLAB ``c2d``;
    returns (num_d, den_d) in powers of z (highest first), den_d monic."""
    A, B, C, D = tf2ss(num, den)
    Ad, Bd, Cd, Dd = c2d_ss(A, B, C, D, Ts, method)
    if Ad.size == 0:
        return np.array([Dd[0, 0]]), np.array([1.0])
    den_d = np.poly(Ad)
    num_d = np.poly(Ad - Bd @ Cd) + (Dd[0, 0] - 1) * den_d
    return num_d, den_d


class TransferFunction(Block):
    """A continuous num(s)/den(s), discretised at the controller's Ts with :func:`c2d_ss`
    ("zoh" or "tustin") and run as x(k+1) = Ad x + Bd u, y = Cd x + Dd u. The coefficients
    are fixed at build time (not tunable). ``init="steady"``: x = (I - Ad)^-1 Bd u(0)."""

    def __init__(self, num, den, method="tustin", init=0.0):
        self.num, self.den, self.method, self.init = num, den, method, self._init(init)

    def build(self, b, u):
        Ad, Bd, Cd, Dd = c2d_ss(*tf2ss(self.num, self.den), b.Ts, self.method)
        n = Ad.shape[0]
        if n == 0:
            return float(Dd[0, 0]) * u
        if self.init == "steady":
            gain = np.linalg.solve(np.eye(n) - Ad, Bd).ravel()
            xs = [b.state(f"x{i}", 0.0, steady=gain[i] * u) for i in range(n)]
        else:
            xs = [b.state(f"x{i}", float(self.init)) for i in range(n)]
        x = ca.vertcat(*xs)
        nxt = ca.mtimes(ca.DM(Ad), x) + ca.DM(Bd) * u
        for i in range(n):
            b.update(xs[i], nxt[i])
        return ca.mtimes(ca.DM(Cd), x)[0] + float(Dd[0, 0]) * u
