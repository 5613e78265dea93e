"""See a system (issue 27): its ports with their domain and what each connects to, its
connections once each, the unconnected ports flagged; dir() and repr() of a component show
its ports; a schematic (Graphviz) with one node per component and one edge per two-port
connection in the domain's colour; the CLI prints and draws them."""
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from prerequisites import require

from hydroflex import System
from hydroflex.components import Cylinder, Hose, Mass, PressureSensor, PressureSource, Tank

SVG = "{http://www.w3.org/2000/svg}"


def small():
    """A supply through a hose (a subsystem: volume + loss) into a cylinder's piston side
    and a pressure sensor (one three-port connection); the rod pushes a mass; the rod side,
    the housing, the sensor's output and a tank are left open."""
    s = System("small")
    s.add(src=PressureSource(p=100e5), hose=Hose(), cyl=Cylinder(), load=Mass(m=100.0),
          sensor=PressureSensor(), tank=Tank())
    s.connect(s.src.port, s.hose.a)
    s.connect(s.hose.b, s.cyl.a, s.sensor.port)
    s.connect(s.cyl.flange_b, s.load.flange)
    return s


WIRING = {("hydraulic", ("src.port", "hose.volume.port")),
          ("hydraulic", ("hose.loss.b", "cyl.a", "sensor.port")),
          ("translational", ("cyl.flange_b", "load.flange")),
          ("hydraulic", ("hose.volume.port", "hose.loss.a"))}      # inside the hose
OPEN = {"cyl.b", "cyl.flange_a", "sensor.p", "tank.port"}


def test_connections_once_each_against_the_wiring():
    conns = small().connections()
    assert len(conns) == len(WIRING)
    assert {(c.domain, c.ports) for c in conns} == WIRING


def test_ports_with_domain_variables_peers_and_the_open_ones_flagged():
    ports = {p.path: p for p in small().ports()}
    assert {k for k, p in ports.items() if not p.connected} == OPEN
    assert ports["cyl.a"].domain == "hydraulic"
    assert ports["cyl.a"].variables == {"p": "Pa", "q": "m^3/s"}
    assert set(ports["cyl.a"].connected_to) == {"hose.loss.b", "sensor.port"}
    # the hose's volume port is in two connections: one connection set of three ports
    assert set(ports["hose.volume.port"].connected_to) == {"src.port", "hose.loss.a"}
    assert ports["load.flange"].domain == "translational"
    assert ports["load.flange"].connected_to == ("cyl.flange_b",)
    assert ports["sensor.p"].domain == "signal" and ports["sensor.p"].causality == "output"
    text = small().wiring()
    assert "ports (4 unconnected)" in text
    assert sum("UNCONNECTED" in line for line in text.splitlines()) == 4


def test_dir_and_repr_show_the_ports():
    s = small()
    assert {"a", "b", "flange_a", "flange_b"} <= set(dir(s.cyl))
    assert {"src", "hose", "cyl"} <= set(dir(s))
    assert "a (hydraulic)" in repr(s.cyl) and "flange_b (translational)" in repr(s.cyl)


def _need_dot():
    require(shutil.which("dot"), "Graphviz's dot is not installed (Debian package graphviz)")


def _svg_counts(text):
    root = ET.fromstring(text)
    groups = list(root.iter(f"{SVG}g"))
    nodes = [g.find(f"{SVG}title").text for g in groups if g.get("class") == "node"]
    edges = [g for g in groups if (g.get("class") or "").startswith("edge")]
    clusters = [g.find(f"{SVG}title").text for g in groups if g.get("class") == "cluster"]
    return nodes, edges, clusters


def test_schematic_one_node_per_component_one_edge_per_connection_coloured_by_domain():
    _need_dot()
    from hydroflex.schematic import DOMAIN_COLOURS, svg
    nodes, edges, clusters = _svg_counts(svg(small()))
    leaves = {"src", "hose.volume", "hose.loss", "cyl", "load", "sensor", "tank"}
    assert set(nodes) - {n for n in nodes if n.startswith("junction_")} == leaves
    assert len(nodes) == len(leaves) + 1                 # one junction: the 3-port connection
    assert clusters == ["cluster_hose"]
    # three two-port connections (one edge each) and the junction's three edges
    assert len(edges) == 3 + 3
    for e in edges:
        domain = e.get("class").split()[1]
        strokes = {p.get("stroke") for p in e.iter(f"{SVG}path")}
        assert strokes == {DOMAIN_COLOURS[domain]}
    assert sorted(e.get("class").split()[1] for e in edges).count("translational") == 1
    # a notebook shows the same picture (rich display)
    assert _svg_counts(small()._repr_svg_())[0] == nodes


def test_schematic_without_dot_names_the_debian_package(monkeypatch):
    pytest.importorskip("graphviz")
    from hydroflex import schematic
    monkeypatch.setattr(schematic.shutil, "which", lambda name: None)
    with pytest.raises(schematic.SchematicError, match="Debian package graphviz"):
        schematic.svg(small())
    assert small()._repr_svg_() is None                  # a notebook falls back to repr


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "hydroflex.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_cli_describe_connections_and_draw_schematic(tmp_path):
    out = _cli("describe", "rig", "--connections", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "[hydraulic] supply.port -- orifice.a" in out.stdout
    assert "ports (0 unconnected)" in out.stdout
    _need_dot()
    svg_file = tmp_path / "rig.svg"
    out = _cli("draw", "rig", "--schematic", str(svg_file), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    nodes, edges, _ = _svg_counts(svg_file.read_text())
    assert len([n for n in nodes if not n.startswith("junction_")]) == 8
    assert not list(tmp_path.glob("*.part"))
