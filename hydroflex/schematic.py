"""A schematic picture of a System with Graphviz: components as boxes grouped by subsystem
(a cluster per nested System), connections as edges coloured by domain.

Needs the ``graphviz`` Python package (a dependency) and Graphviz's ``dot`` program (the
Debian package ``graphviz``).  A two-port connection is one edge labelled with the two port
names; a connection of n > 2 ports is a junction point with n edges.  Nothing here imports
the rest of hydroflex: a System is read through ``walk()``, ``connections()`` and its parts.
"""
from __future__ import annotations

import os
import shutil
import tempfile

__all__ = ["DOMAIN_COLOURS", "SchematicError", "schematic", "write_schematic", "svg"]

DOMAIN_COLOURS = {"hydraulic": "#1f77b4", "translational": "#2ca02c", "rotational": "#ff7f0e",
                  "planar": "#9467bd", "signal": "#7f7f7f"}
"""Edge colour of each connector domain (others: black)."""


class SchematicError(RuntimeError):
    """The schematic cannot be drawn (Graphviz missing, an unknown output format)."""


def _require():
    try:
        import graphviz
    except ImportError:
        raise SchematicError("the schematic needs the Python package graphviz "
                             "(pip install graphviz)") from None
    if shutil.which("dot") is None:
        raise SchematicError("the schematic needs Graphviz's `dot` program: install the Debian "
                             "package graphviz (apt-get install graphviz)")
    return graphviz


def _node(comp) -> str:
    return comp.path or comp.name


def _add_members(graph, comp, graphviz):
    for child in comp._children.values():
        if child._children:
            with graph.subgraph(name=f"cluster_{_node(child)}") as sub:
                sub.attr(label=f"{child.name} ({type(child).__name__})", style="rounded",
                         color="#999999")
                _add_members(sub, child, graphviz)
        else:
            graph.node(_node(child), f"{child.name}\n{type(child).__name__}", shape="box")


def schematic(system):
    """The Graphviz Digraph of ``system`` (see the module docstring)."""
    graphviz = _require()
    g = graphviz.Digraph(system.name, graph_attr={"rankdir": "LR", "compound": "true"},
                         node_attr={"fontname": "Helvetica", "fontsize": "10"},
                         edge_attr={"fontname": "Helvetica", "fontsize": "8", "dir": "none"})
    _add_members(g, system, graphviz)
    ports = {}
    for comp in system.walk():
        for port in comp._ports.values():
            ports[port.path] = port
    for k, conn in enumerate(system.connections()):
        colour = DOMAIN_COLOURS.get(conn.domain, "black")
        owners = [_node(ports[p].owner) for p in conn.ports]
        names = [ports[p].name for p in conn.ports]
        if len(conn.ports) == 2:
            g.edge(owners[0], owners[1], color=colour, tooltip=" -- ".join(conn.ports),
                   taillabel=names[0], headlabel=names[1], **{"class": conn.domain})
        else:
            hub = f"junction_{k}"
            g.node(hub, "", shape="point", color=colour)
            for owner, name, path in zip(owners, names, conn.ports):
                g.edge(hub, owner, color=colour, headlabel=name, tooltip=path,
                       **{"class": conn.domain})
    return g


def svg(system) -> str:
    """The schematic as SVG text."""
    return schematic(system).pipe(format="svg").decode()


def write_schematic(system, out) -> str:
    """Write the schematic to ``out`` (.svg, .png or .pdf) through a temporary file renamed
    into place; returns the path."""
    fmt = os.path.splitext(str(out))[1].lower().lstrip(".")
    if fmt not in ("svg", "png", "pdf"):
        raise SchematicError(f"--schematic {out}: the file must end in .svg, .png or .pdf")
    data = schematic(system).pipe(format=fmt)
    folder = os.path.dirname(os.path.abspath(str(out)))
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=f".{fmt}.part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return str(out)
