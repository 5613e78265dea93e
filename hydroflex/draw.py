"""Side view of a planar multibody model, drawn from its own simulated frame positions.

``draw(model_or_dataset, ax=None, time=0.0, out=None, title=None)`` takes a result of
``simulate(..., variables="all")`` (every frame position by dotted path, e.g.
``boom.frame_a.x``) or a System / CompiledModel, which it simulates for one tiny step from its
default initial point.  It finds the planar parts by component type (a System: the classes of
its components; a result: the variable-name patterns those classes leave, see
:func:`planar_parts`) and draws each at time ``time`` [s]:

=================  ===========================================================================
bar                thick line frame_a -> frame_b, dot at the centre of mass
body               dot at the centre of mass (its shape shows through its rigid offsets)
point mass         square
rigid offset       thin line frame_a -> frame_b (a FixedTranslation)
revolute joint     small open circle (a smaller one for a lone GBE bending joint)
prismatic joint    dashed line frame_a -> frame_b
line force         dotted line frame_a -> frame_b
cylinder           rod: thin line frame_a -> frame_b; barrel: thick line from frame_a, as long
                   as the retracted pin-to-pin length L0 (``closed.L``; else half the length)
flexible beam      polyline through the frames of its segments (a GBEBeam)
tyre               circle of the free radius (``spring.s0``) about the hub
ground             Fixed frames as triangles; the line y = 0 when the model has tyres
=================  ===========================================================================

Each artist's gid is ``"<component path>:<role>"`` (e.g. ``"lift:barrel"``), so a drawing can be
checked against the result.  Coordinates in metres, equal aspect.
"""
from __future__ import annotations

import json
import math

import numpy as np

from .atomic import atomic_write, check_output
from .core import Component, ModelError

KINDS = ("cylinder", "tyre", "beam", "bar", "body", "pointmass", "link", "revolute",
         "bending", "prismatic", "lineforce", "fixed")
COMPOSITES = ("cylinder", "tyre", "beam")      # their parts are drawn as one
MAIN = ("cylinder", "tyre", "beam", "bar", "body", "pointmass")   # labelled by name
STYLE = {
    "bar": dict(color="#1f4e99", lw=4.0, solid_capstyle="round", zorder=3),
    "link": dict(color="0.45", lw=1.0, zorder=2),
    "rod": dict(color="0.25", lw=1.8, solid_capstyle="butt", zorder=4),
    "barrel": dict(color="#c0392b", lw=7.0, solid_capstyle="butt", zorder=5),
    "beam": dict(color="#e67e22", lw=3.0, marker="o", ms=2.5, zorder=4),
    "prismatic": dict(color="0.35", lw=1.2, ls="--", zorder=2),
    "lineforce": dict(color="0.35", lw=1.2, ls=":", zorder=2),
    "ground": dict(color="#6d4c2f", lw=1.5, zorder=1),
}


class NoFramesError(ModelError):
    """The model has no planar frames (or none was recorded in the result)."""


# ----------------------------------------------------------------------------- finding parts
def _class_kind(comp) -> str | None:
    """Kind of a component instance by its class (subclasses included)."""
    from hydroflex.components import PlanarCylinder, Tyre
    from hydroflex.components import planar as pl
    from hydroflex.components.beam import BendingJoint, GBEBeam
    table = ((PlanarCylinder, "cylinder"), (Tyre, "tyre"), (GBEBeam, "beam"),
             (pl.Bar, "bar"), (pl.Body, "body"), (pl.PointMass, "pointmass"),
             (pl.FixedTranslation, "link"), (pl.Revolute, "revolute"),
             (BendingJoint, "bending"), (pl.Prismatic, "prismatic"),
             (pl.LineForce, "lineforce"), (pl.Fixed, "fixed"))
    return next((kind for cls, kind in table if isinstance(comp, cls)), None)


_FRAME = {"x", "y", "phi", "fx", "fy", "tau"}


def _name_kind(heads: set, sub: dict) -> str | None:
    """Kind of a component from the names below it: ``heads`` = first name parts below its
    path, ``sub`` = {head: the heads below that}.  Mirrors the classes in _class_kind."""
    frame = lambda h: _FRAME <= sub.get(h, set())
    two = frame("frame_a") and frame("frame_b")
    if {"line", "closed", "cyl"} <= heads and {"frame_a", "frame_b", "length"} <= sub["line"]:
        return "cylinder"
    if {"spring", "hub", "deflection"} <= heads and "frame" in sub["hub"]:
        return "tyre"
    if {"seg0", "j1"} <= heads and "theta" in sub["j1"]:
        return "beam"
    if two and {"x", "y", "phi", "vx", "vy", "w"} <= heads:
        return "bar"
    if frame("frame") and {"x", "y", "phi", "vx", "vy", "w"} <= heads:
        return "body"
    if frame("frame") and {"x", "y", "vx", "vy"} <= heads and "phi" not in heads:
        return "pointmass"
    if two and {"phi_rel", "w_rel"} <= heads:
        return "revolute"
    if two and {"theta", "omega", "M"} <= heads:
        return "bending"
    if two and {"s", "v", "f"} <= heads:
        return "prismatic"
    if two and {"length", "flange_a", "flange_b"} <= heads:
        return "lineforce"
    own = heads - {"rx", "ry", "x0", "y0", "phi0"}     # the parameters, if recorded
    if two and own == {"frame_a", "frame_b"}:
        return "link"
    if frame("frame") and own == {"frame"}:
        return "fixed"
    return None


def _keep_outermost(kinds: dict) -> dict:
    """Drop parts inside a composite (a cylinder's line, a tyre's spring and hub, a beam's
    segments and joints)."""
    comps = [p for p, k in kinds.items() if k in COMPOSITES]
    return {p: k for p, k in kinds.items()
            if not any(p.startswith(c + ".") for c in comps)}


def planar_parts(source) -> dict[str, str]:
    """{component path: kind} of the drawable planar parts of a System (by class) or of a
    result Dataset / list of variable names (by name pattern); kinds as in ``KINDS``."""
    if isinstance(source, Component):
        kinds = {c.path: k for c in source.walk() if c.path and (k := _class_kind(c))}
        return _keep_outermost(kinds)
    names = list(source.data_vars) if hasattr(source, "data_vars") else list(source)
    if hasattr(source, "attrs"):        # parameters, if the result records them
        names += list(json.loads(source.attrs.get("parameters", "{}")))
    tree: dict[str, dict[str, set]] = {}    # path -> {head: heads below it}
    for name in names:
        if name.startswith("der("):
            continue
        parts = name.split(".")
        for i in range(1, len(parts)):
            below = tree.setdefault(".".join(parts[:i]), {}).setdefault(parts[i], set())
            if i + 1 < len(parts):
                below.add(parts[i + 1])
    kinds = {}
    for path in sorted(tree, key=lambda p: p.count(".")):
        sub = tree[path]
        if any(path.startswith(c + ".") for c, k in kinds.items() if k in COMPOSITES):
            continue
        kind = _name_kind(set(sub), sub)
        if kind:
            kinds[path] = kind
    return _keep_outermost(kinds)


def _has_planar_frames(system: Component) -> bool:
    return any(p.type.domain == "planar" for c in system.walk() for p in c._ports.values())


# ----------------------------------------------------------------------------- simulation
def _run_kwargs(de: dict) -> dict:
    """simulate() keywords for the model's own initialisation in ``default_experiment``:
    ``init`` as a mode or a dict {mode, fix, free}, and ``start``/``fix``/``free`` keys."""
    kw = {}
    spec = de.get("init")
    if isinstance(spec, dict):
        kw["init"] = spec.get("mode", "start")
        for key in ("start", "fix", "free"):
            if spec.get(key) is not None:
                kw[key] = spec[key]
    elif spec is not None:
        kw["init"] = spec
    for key in ("start", "fix", "free"):
        if de.get(key) is not None:
            kw[key] = de[key]
    return kw


def result_for_drawing(model, time=0.0):
    """The result :func:`draw` draws for a System or CompiledModel: simulated with
    ``variables="all"`` from its default initial point (``default_experiment``) up to
    ``time`` [s], one 1 us step for time 0."""
    from .simulate import simulate
    de = model.__dict__.get("default_experiment", {}) if isinstance(model, Component) \
        else dict(model.default_experiment)
    if not math.isfinite(time):
        raise ModelError(f"time = {time}: must be a finite number of seconds")
    if time > 0:
        n = max(1, math.ceil(time / float(de.get("dt", 1e-3)) - 1e-9))
        t_end, dt = float(time), float(time) / n
    else:
        t_end = dt = 1e-6
    return simulate(model, t_end=t_end, dt=dt, variables="all", **_run_kwargs(de))


# ----------------------------------------------------------------------------- drawing
class _At:
    """Values of a result at one time index."""

    def __init__(self, ds, k):
        self.ds, self.k = ds, k
        self.params = json.loads(ds.attrs.get("parameters", "{}"))

    def __call__(self, name):
        return float(self.ds[name].values[self.k])

    def xy(self, frame):
        return np.array([self(f"{frame}.x"), self(f"{frame}.y")])

    def param(self, name, default=None):
        return float(self.params[name]) if name in self.params else default


def _segments(at, path):
    """Frame points of a GBE beam root to tip: seg0.frame_a, then each segment's frame_b."""
    n = 0
    while f"{path}.seg{n + 1}.frame_b.x" in at.ds:
        n += 1
    return np.array([at.xy(f"{path}.seg0.frame_a")]
                    + [at.xy(f"{path}.seg{i}.frame_b") for i in range(n + 1)])


def _along(a, b, gap=5.0):
    """Label spec (point, angle [deg], offset [pt], alignment) beside the line a-b."""
    e = np.asarray(b, float) - np.asarray(a, float)
    if e[0] < 0 or (e[0] == 0 and e[1] < 0):
        e = -e
    n = np.array([-e[1], e[0]]) / max(float(np.hypot(*e)), 1e-12)
    return (np.add(a, b) / 2, math.degrees(math.atan2(e[1], e[0])), tuple(gap * n), "center")


def _line(ax, p, q, gid, style, label=None):
    (ln,) = ax.plot([p[0], q[0]], [p[1], q[1]], gid=gid, label=label, **STYLE[style])
    return ln


def _draw_part(ax, at, path, kind, seen, points):
    """Draw one part; ``seen`` collects the kinds for the legend, ``points`` the extent.
    Returns its label spec (point, angle, offset, alignment), or None."""
    from matplotlib.patches import Circle
    first = kind not in seen
    seen.add(kind)
    lab = lambda text: text if first else None
    if kind == "bar":
        a, b = at.xy(f"{path}.frame_a"), at.xy(f"{path}.frame_b")
        _line(ax, a, b, f"{path}:bar", "bar", lab("bar"))
        c = np.array([at(f"{path}.x"), at(f"{path}.y")])
        ax.plot(*c, "o", color="white", mec=STYLE["bar"]["color"], ms=3.5, zorder=6,
                gid=f"{path}:centre")
        points += [a, b]
        return _along(a, b)
    if kind in ("body", "pointmass"):
        c = at.xy(f"{path}.frame")
        marker = "o" if kind == "body" else "s"
        ax.plot(*c, marker, color="black", ms=7 if kind == "body" else 6, zorder=7,
                gid=f"{path}:{kind}",
                label=lab("body (centre of mass)" if kind == "body" else "point mass"))
        points.append(c)
        return c, 0.0, (0, 6), "center"
    if kind in ("link", "prismatic", "lineforce"):
        a, b = at.xy(f"{path}.frame_a"), at.xy(f"{path}.frame_b")
        text = {"link": "rigid offset", "prismatic": "prismatic joint",
                "lineforce": "line force"}[kind]
        _line(ax, a, b, f"{path}:{kind}", kind, lab(text))
        points += [a, b]
        return None
    if kind in ("revolute", "bending"):
        a = at.xy(f"{path}.frame_a")
        ax.plot(*a, "o", color="white", mec="black", mew=1.2, ms=6 if kind == "revolute" else 4,
                zorder=8, gid=f"{path}:joint",
                label=lab("revolute joint" if kind == "revolute" else "bending joint"))
        points.append(a)
        return None
    if kind == "fixed":
        a = at.xy(f"{path}.frame")
        ax.plot(*a, "^", color="#6d4c2f", ms=9, zorder=1.5, gid=f"{path}:fixed",
                label=lab("ground frame (Fixed)"))
        points.append(a)
        return None
    if kind == "cylinder":
        a, b = at.xy(f"{path}.line.frame_a"), at.xy(f"{path}.line.frame_b")
        d = float(np.hypot(*(b - a)))
        L0 = at.param(f"{path}.closed.L")
        barrel = min(L0, d) if L0 is not None and L0 > 0 else d / 2
        e = (b - a) / d if d > 0 else np.zeros(2)
        _line(ax, a, b, f"{path}:rod", "rod", lab("cylinder rod"))
        _line(ax, a, a + barrel * e, f"{path}:barrel", "barrel", lab("cylinder barrel"))
        points += [a, b]
        return _along(a, b)
    if kind == "beam":
        P = _segments(at, path)
        ax.plot(P[:, 0], P[:, 1], gid=f"{path}:beam", label=lab("flexible beam (GBE)"),
                **STYLE["beam"])
        points += list(P)
        return _along(P[0], P[-1])
    if kind == "tyre":
        hub = at.xy(f"{path}.hub.frame")
        contact = at.xy(f"{path}.spring.frame_a")
        r = at.param(f"{path}.spring.s0", float(np.hypot(*(hub - contact))))
        ax.add_patch(Circle(hub, r, facecolor="0.85", edgecolor="black", lw=1.5, zorder=0.5,
                            gid=f"{path}:tyre", label=lab("tyre (free radius)")))
        ax.plot(*hub, "o", color="black", ms=3, zorder=7, gid=f"{path}:hub")
        points += [hub + [r, r], hub - [r, r]]
        return hub, 0.0, (0, -14), "center"
    raise AssertionError(kind)


def draw(model_or_dataset, ax=None, time=0.0, out=None, title=None, *, labels=True,
         ground="auto", legend=True):
    """Side view of a planar model at ``time`` [s]; returns the matplotlib Axes.

    ``model_or_dataset``: a result of ``simulate(..., variables="all")`` or a System /
    CompiledModel (simulated from its default initial point up to ``time``, one 1 us step for
    time 0).  ``ax``: axes to draw on (new figure if None; without pyplot when ``out`` is
    given).  ``out``: PNG/PDF/SVG path to save.  ``labels``: name the main parts;
    ``ground``: the line y = 0 (True, False, or "auto": when the model has tyres).
    Raises NoFramesError (a ModelError) for a model without planar frames.
    """
    source = model_or_dataset
    if out is not None:                     # before the simulation it may need
        check_output(out, "out")
    if hasattr(source, "data_vars"):
        ds, name = source, source.attrs.get("model", "result")
        kinds = planar_parts(ds)
    else:
        name = getattr(source, "name", "model")
        if isinstance(source, Component) and not _has_planar_frames(source):
            raise NoFramesError(f"model {name!r} has no planar frames to draw")
        ds = result_for_drawing(source, float(time))
        kinds = planar_parts(source) if isinstance(source, Component) else planar_parts(ds)
    if not kinds:
        hint = (" (or the result lacks them: draw needs simulate(..., variables='all'))"
                if hasattr(source, "data_vars") else "")
        raise NoFramesError(f"model {name!r} has no planar frames to draw{hint}")
    t = ds["time"].values
    k = int(np.argmin(np.abs(t - time)))
    step = float(np.min(np.diff(t))) if t.size > 1 else 0.0
    if abs(t[k] - time) > 0.5 * step + 1e-9 * max(1.0, abs(time)):
        raise ModelError(f"time {time:g} s is outside the result ({t[0]:g} .. {t[-1]:g} s)")
    at = _At(ds, k)

    if ax is None:
        if out is not None:
            from matplotlib.figure import Figure
            fig = Figure(figsize=(10, 5))
        else:
            import matplotlib.pyplot as plt
            fig = plt.figure(figsize=(10, 5))
        ax = fig.add_subplot()
    seen, points, spots = set(), [], {}
    for path in sorted(kinds, key=lambda p: KINDS.index(kinds[p])):
        spot = _draw_part(ax, at, path, kinds[path], seen, points)
        if spot is not None and kinds[path] in MAIN:
            spots[path] = spot
    P = np.array(points)
    lo, hi = P.min(axis=0), P.max(axis=0)
    pad = 0.08 * max(float(np.max(hi - lo)), 0.1)
    if ground is True or (ground == "auto" and "tyre" in seen):
        _line(ax, [lo[0] - pad, 0.0], [hi[0] + pad, 0.0], "ground:line", "ground", "ground y = 0")
        lo[1] = min(lo[1], 0.0)
    if labels:
        for path, (xy, angle, offset, ha) in spots.items():
            ax.annotate(path, xy, xytext=offset, textcoords="offset points", fontsize=7,
                        rotation=angle, rotation_mode="anchor", ha=ha,
                        va="bottom" if offset[1] >= 0 else "top",
                        color="0.1", zorder=9, gid=f"{path}:label",
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7))
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.25)
    ax.set_title(title if title is not None else f"{name} at t = {t[k]:g} s")
    if legend:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if out is not None:
        with atomic_write(out) as tmp:
            ax.figure.savefig(tmp, dpi=150, bbox_inches="tight")
    return ax

