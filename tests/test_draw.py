"""Side-view drawings of planar models: the drawn geometry is the simulated geometry."""
import math

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import hydroflex as hf  # noqa: E402
from hydroflex import cli  # noqa: E402
from hydroflex.components import PlanarCylinder, Tyre  # noqa: E402
from hydroflex.components import planar as pl  # noqa: E402
from hydroflex.components.beam import GBEBeam  # noqa: E402
from hydroflex.draw import (NoFramesError, _run_kwargs, draw, planar_parts,  # noqa: E402
                            result_for_drawing)

PNG = b"\x89PNG\r\n\x1a\n"


def _artist(ax, gid):
    found = [a for a in [*ax.lines, *ax.patches, *ax.texts] if a.get_gid() == gid]
    assert len(found) == 1, (gid, len(found))
    return found[0]


def _xy(ds, frame, k):
    return np.array([float(ds[f"{frame}.x"][k]), float(ds[f"{frame}.y"][k])])


def _line_ends(ax, gid):
    ln = _artist(ax, gid)
    return np.array([ln.get_xdata(), ln.get_ydata()], float).T


def fourbar():
    """Crank 0.3 m, coupler 1.0 m, rocker 0.8 m on pins 0.9 m apart (tests/test_planar.py)."""
    a, b, c, d, th = 0.3, 1.0, 0.8, 0.9, 1.0
    Bx, By = a * math.cos(th), a * math.sin(th)
    L = math.hypot(d - Bx, By)
    A = (b * b - c * c + L * L) / (2 * L)
    h = math.sqrt(b * b - A * A)
    Cx = Bx + (A * (d - Bx) + h * By) / L
    Cy = By + (-A * By + h * (d - Bx)) / L
    s = hf.System("fourbar")
    s.add(g2=pl.Fixed(), g4=pl.Fixed(x0=d), j2=pl.Revolute(), j3=pl.Revolute(),
          j4=pl.Revolute(), j5=pl.Revolute(),
          crank=pl.Bar(m=2.0, L=a, start={"phi": th}, guess={"x": Bx / 2, "y": By / 2}),
          coupler=pl.Bar(m=3.0, L=b, guess={"x": (Bx + Cx) / 2, "y": (By + Cy) / 2,
                                            "phi": math.atan2(Cy - By, Cx - Bx)}),
          rocker=pl.Bar(m=2.5, L=c, guess={"x": (d + Cx) / 2, "y": Cy / 2,
                                           "phi": math.atan2(Cy, Cx - d)}))
    for p, q in ((s.g2.frame, s.j2.frame_a), (s.j2.frame_b, s.crank.frame_a),
                 (s.crank.frame_b, s.j3.frame_a), (s.j3.frame_b, s.coupler.frame_a),
                 (s.coupler.frame_b, s.j4.frame_a), (s.j4.frame_b, s.rocker.frame_b),
                 (s.rocker.frame_a, s.j5.frame_b), (s.j5.frame_a, s.g4.frame)):
        s.connect(p, q)
    return s


def test_fourbar_drawing_is_the_simulated_geometry(tmp_path):
    s = fourbar()
    ds = hf.simulate(s, t_end=0.2, dt=0.05)
    kinds = planar_parts(ds)
    assert kinds == planar_parts(s)           # name patterns agree with the classes
    assert kinds == {"g2": "fixed", "g4": "fixed", "crank": "bar", "coupler": "bar",
                     "rocker": "bar", "j2": "revolute", "j3": "revolute", "j4": "revolute",
                     "j5": "revolute"}
    out = tmp_path / "fourbar.png"
    ax = draw(ds, time=0.2, out=out)
    assert out.read_bytes()[:8] == PNG
    k = 4                                      # t = 0.2 s: the crank has swung
    assert float(ds["crank.phi"][k]) != pytest.approx(1.0, abs=1e-3)
    for bar in ("crank", "coupler", "rocker"):
        np.testing.assert_allclose(_line_ends(ax, f"{bar}:bar"),
                                   [_xy(ds, f"{bar}.frame_a", k), _xy(ds, f"{bar}.frame_b", k)],
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(_line_ends(ax, f"{bar}:centre")[0],
                                   [float(ds[f"{bar}.x"][k]), float(ds[f"{bar}.y"][k])], atol=1e-12)
    for j in ("j2", "j3", "j4", "j5"):
        np.testing.assert_allclose(_line_ends(ax, f"{j}:joint")[0], _xy(ds, f"{j}.frame_a", k),
                                   atol=1e-12)
    # no tyres: no ground line, the Fixed frames as anchors; equal aspect, axes in metres
    assert not [ln for ln in ax.lines if ln.get_gid() == "ground:line"]
    np.testing.assert_allclose(_line_ends(ax, "g4:fixed")[0], [0.9, 0.0])
    assert ax.get_aspect() == 1.0 and ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert _artist(ax, "coupler:label").get_text() == "coupler"
    with pytest.raises(hf.ModelError, match="outside the result"):
        draw(ds, time=1.0)


def zoo():
    """One of each drawable part: a pendulum arm with a body on a rigid offset, held by a
    closed cylinder; a GBE beam with a tip mass; a tyre on the ground."""
    s = hf.System("zoo")
    s.add(g=pl.Fixed(), g_beam=pl.Fixed(x0=2.0, y0=1.0), g_tyre=pl.Fixed(x0=4.0),
          g_cyl=pl.Fixed(x0=1.0, y0=-0.8), pivot=pl.Revolute(),
          arm=pl.Bar(m=5.0, L=1.0, start={"phi": 0.0}, guess={"x": 0.5}),
          offset=pl.FixedTranslation(rx=0.0, ry=0.3),
          blob=pl.Body(m=2.0, I=0.01, guess={"x": 1.0, "y": 0.3}),
          cyl=PlanarCylinder(L0=0.6, A_a=1e-3, A_b=5e-4, stroke=0.5, guess={"x": 0.2}),
          beam=GBEBeam(n=3, L=0.9, M=3.0, EI=1e5, x0=2.0, y0=1.0),
          tip=pl.PointMass(m=1.0, guess={"x": 2.9, "y": 1.0}),
          tyre=Tyre(r=0.4, m=20.0, guess_deflection=-1e-4))
    for p, q in ((s.g.frame, s.pivot.frame_a), (s.pivot.frame_b, s.arm.frame_a),
                 (s.arm.frame_b, s.offset.frame_a), (s.offset.frame_b, s.blob.frame),
                 (s.g_beam.frame, s.beam.frame_a), (s.beam.frame_b, s.tip.frame),
                 (s.g_tyre.frame, s.tyre.frame_a)):
        s.connect(p, q)
    s.connect(s.g_cyl.frame, s.cyl.frame_a)
    s.connect(s.arm.frame_b, s.cyl.frame_b)
    return s


def test_every_part_drawn_from_a_system(tmp_path):
    s = zoo()
    out = tmp_path / "zoo.png"
    ax = draw(s, out=out)                      # one tiny step from the default start
    assert out.read_bytes()[:8] == PNG
    ds = result_for_drawing(s)
    kinds = planar_parts(s)
    assert kinds == planar_parts(ds)
    assert {k: v for k, v in kinds.items() if not k.startswith("g")} == {
        "pivot": "revolute", "arm": "bar", "offset": "link", "blob": "body",
        "cyl": "cylinder", "beam": "beam", "tip": "pointmass", "tyre": "tyre"}
    a, b = _xy(ds, "cyl.line.frame_a", 0), _xy(ds, "cyl.line.frame_b", 0)
    np.testing.assert_allclose(_line_ends(ax, "cyl:rod"), [a, b], atol=1e-9)
    barrel = _line_ends(ax, "cyl:barrel")
    np.testing.assert_allclose(barrel[0], a, atol=1e-9)
    assert np.hypot(*(barrel[1] - barrel[0])) == pytest.approx(0.6)     # L0
    np.testing.assert_allclose(_line_ends(ax, "offset:link"),
                               [_xy(ds, "arm.frame_b", 0), _xy(ds, "blob.frame", 0)], atol=1e-9)
    np.testing.assert_allclose(_line_ends(ax, "blob:body")[0], [1.0, 0.3], atol=1e-6)
    np.testing.assert_allclose(_line_ends(ax, "tip:pointmass")[0], _xy(ds, "tip.frame", 0),
                               atol=1e-9)
    beam = _line_ends(ax, "beam:beam")
    assert beam.shape == (5, 2)                # root, 3 joints, tip
    np.testing.assert_allclose(beam[0], [2.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(beam[-1], _xy(ds, "tip.frame", 0), atol=1e-9)
    wheel = _artist(ax, "tyre:tyre")
    np.testing.assert_allclose(wheel.center, _xy(ds, "tyre.hub.frame", 0), atol=1e-9)
    assert wheel.radius == pytest.approx(0.4)
    assert _line_ends(ax, "ground:line")[:, 1].tolist() == [0.0, 0.0]   # tyres: ground y = 0
    labels = {t.get_text() for t in ax.texts}
    assert {"arm", "blob", "cyl", "beam", "tip", "tyre"} <= labels


def test_no_planar_frames(tmp_path, capsys, monkeypatch):
    with pytest.raises(NoFramesError, match="model 'rig' has no planar frames to draw"):
        draw(hf.load_model("rig"))
    assert cli.main(["draw", "rig", "--out", str(tmp_path / "rig.png")]) == 2
    assert "model 'rig' has no planar frames to draw" in capsys.readouterr().err
    assert not (tmp_path / "rig.png").exists()
    # a result without the frame variables
    s = fourbar()
    with pytest.raises(NoFramesError, match="variables='all'"):
        draw(hf.simulate(s, t_end=0.05, dt=0.05, variables="outputs"))
    # the command on a shipped planar model
    from hydroflex import models
    monkeypatch.setitem(models.MODELS, "fourbar", fourbar)
    out = tmp_path / "sub" / "fourbar.png"
    assert cli.main(["draw", "fourbar", "--out", str(out), "--time", "0.1"]) == 0
    assert out.read_bytes()[:8] == PNG


def test_default_experiment_initialisation_is_passed_on():
    ds = result_for_drawing(fourbar(), time=0.0125)        # default dt 1e-3 s: 13 steps
    assert float(ds.time[-1]) == pytest.approx(0.0125) and ds.time.size == 14
    assert _run_kwargs({"t_end": 1.0, "dt": 1e-3}) == {}
    assert _run_kwargs({"init": "steady"}) == {"init": "steady"}
    spec = {"mode": "steady", "fix": {"a.x": 1.0}, "free": ["*.p"]}
    assert _run_kwargs({"init": spec}) == {"init": "steady", "fix": {"a.x": 1.0},
                                           "free": ["*.p"]}
    assert _run_kwargs({"init": "steady", "fix": {"b": 2.0}, "free": ["q"]}) == {
        "init": "steady", "fix": {"b": 2.0}, "free": ["q"]}


@pytest.mark.slow
def test_loader_side_view(tmp_path):
    from hydroflex.machines.loader import GEOMETRY, loader_prop
    s = loader_prop()
    out = tmp_path / "loader.png"
    ax = draw(s, out=out)
    assert out.read_bytes()[:8] == PNG
    ds = result_for_drawing(s)
    kinds = planar_parts(s)
    assert kinds == planar_parts(ds)
    assert {p: kinds[p] for p in ("boom", "bar", "link", "attachment", "lift", "tilt", "stab",
                                  "flex", "front_tyre", "rear_tyre", "load")} == {
        "boom": "bar", "bar": "bar", "link": "bar", "attachment": "body", "lift": "cylinder",
        "tilt": "cylinder", "stab": "cylinder", "flex": "beam", "front_tyre": "tyre",
        "rear_tyre": "tyre", "load": "pointmass"}
    for cyl in ("lift", "tilt", "stab"):
        a, b = _xy(ds, f"{cyl}.line.frame_a", 0), _xy(ds, f"{cyl}.line.frame_b", 0)
        np.testing.assert_allclose(_line_ends(ax, f"{cyl}:rod"), [a, b], atol=1e-9)
        np.testing.assert_allclose(_line_ends(ax, f"{cyl}:barrel")[0], a, atol=1e-9)
    np.testing.assert_allclose(_line_ends(ax, "boom:bar"),
                               [_xy(ds, "boom.frame_a", 0), _xy(ds, "boom.frame_b", 0)], atol=1e-9)
    beam = _line_ends(ax, "flex:beam")
    assert beam.shape == (GEOMETRY["flex_n"] + 2, 2)
    np.testing.assert_allclose(beam[-1], _xy(ds, "load.frame", 0), atol=1e-9)
    for tyre in ("front_tyre", "rear_tyre"):
        wheel = _artist(ax, f"{tyre}:tyre")
        assert wheel.center[1] - wheel.radius == pytest.approx(0.0, abs=0.02)   # on the ground
