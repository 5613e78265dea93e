"""What a composed system's ports and connections are (compose stage, read only):
:func:`ports` (each port with its domain, variables and the ports it is connected to, the
open ones flagged), :func:`connections` (each ``connect()`` once), :func:`wiring_text`.
``System.ports()``, ``System.connections()`` and ``System.wiring()`` call these; a System
is read through ``walk()`` and its parts, so nothing here imports the rest of hydroflex."""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PortInfo", "Connection", "ports", "connections", "wiring_text"]


@dataclass(frozen=True)
class PortInfo:
    """One port of a component below a system: its dotted path, connector type, domain
    (hydraulic, translational, rotational, planar, signal), variables ``{name: unit}``, the
    ports it is connected to (its connection set, itself excluded) and whether it is
    connected at all (an unconnected port's through variables are 0, a signal input's
    value becomes a model input)."""

    path: str
    connector: str
    domain: str
    variables: dict
    connected_to: tuple
    causality: str | None = None

    @property
    def connected(self) -> bool:
        return bool(self.connected_to)


@dataclass(frozen=True)
class Connection:
    """One ``connect()`` as written: the system that made it, the domain, the port paths."""

    system: str
    domain: str
    ports: tuple


def connections(system) -> list[Connection]:
    """Every ``connect()`` below this system, once each, in the order written."""
    return [Connection(comp.path or system.name, conn[0].type.domain,
                       tuple(p.path for p in conn))
            for comp in system.walk() for conn in comp._connections]


def ports(system) -> list[PortInfo]:
    """Every port of every component below this system (its own ports, not the exposed
    aliases), with what each is connected to; ``connected`` False flags the open ones."""
    sets: dict[int, set] = {}
    for comp in system.walk():
        for conn in comp._connections:
            merged = set().union(*(sets.get(id(p), {id(p)}) for p in conn), map(id, conn))
            for k in merged:
                sets[k] = merged
    out, by_id = [], {}
    for comp in system.walk():
        for port in comp._ports.values():
            if port.owner is comp:
                by_id[id(port)] = port
    for k, port in by_id.items():
        others = tuple(sorted(by_id[j].path for j in sets.get(k, ()) if j != k
                              and j in by_id))
        out.append(PortInfo(port.path, port.type.__name__, port.type.domain,
                            {n: v.unit for n, v in port.vars.items()}, others,
                            port.type.causality))
    return out


def wiring_text(system) -> str:
    """The ports and connections as text (``hydroflex describe MODEL --connections``)."""
    conns = connections(system)
    lines = [f"{system.name}: {len(conns)} connections"]
    for c in conns:
        lines.append(f"  [{c.domain}] " + " -- ".join(c.ports))
    table = ports(system)
    lines.append(f"ports ({sum(not p.connected for p in table)} unconnected):")
    for p in table:
        var = ", ".join(f"{n} [{u}]" for n, u in p.variables.items())
        to = ", ".join(p.connected_to) if p.connected else "UNCONNECTED"
        lines.append(f"  {p.path:32s} {p.domain:13s} {var:24s} -> {to}")
    return "\n".join(lines)
