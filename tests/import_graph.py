"""The import graph of a package tree from its source (no imports run): module-level edges,
all edges (imports inside functions too), and private names imported across modules. Used by
tests/test_layering.py and tools/layering.py."""
import ast
from dataclasses import dataclass, field
from pathlib import Path


def modules(roots):
    """{dotted module name: file} of the packages ``roots`` (directories)."""
    out = {}
    for root in roots:
        root = Path(root)
        if not root.is_dir():
            continue
        for f in root.rglob("*.py"):
            rel = f.relative_to(root.parent).with_suffix("")
            name = ".".join(rel.parts)
            if name.endswith(".__init__"):
                name = name[: -len(".__init__")]
            out[name] = f
    return out


def _resolve(mod, node, is_pkg):
    if node.level == 0:
        return node.module or ""
    parts = mod.split(".")
    base = parts if is_pkg else parts[:-1]
    base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
    return ".".join(base + ([node.module] if node.module else []))


@dataclass
class Graph:
    module_level: dict = field(default_factory=dict)    # module -> modules imported at the top
    everything: dict = field(default_factory=dict)      # ... and inside functions
    private: list = field(default_factory=list)         # "importer <- module._name"


def import_graph(mods) -> Graph:
    g = Graph()
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_pkg = path.name == "__init__.py"
        deps, late = set(), set()
        top = set(map(id, tree.body))
        for node in ast.walk(tree):
            got = set()
            if isinstance(node, ast.ImportFrom):
                target = _resolve(name, node, is_pkg)
                subs = {f"{target}.{a.name}" for a in node.names} & set(mods)
                got |= subs
                if target in mods and len(subs) < len(node.names):
                    got.add(target)                 # names of the module itself, not submodules
                if target in mods and target != name:
                    g.private += [f"{name} <- {target}.{a.name}" for a in node.names
                                  if a.name.startswith("_") and not a.name.startswith("__")]
            elif isinstance(node, ast.Import):
                got |= {a.name for a in node.names if a.name in mods}
            got.discard(name)
            (deps if id(node) in top else late).update(got)
        g.module_level[name] = deps
        g.everything[name] = deps | late
    return g


def cycles(edges):
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))
    for v in list(edges):
        if v not in index:
            visit(v)
    return sccs
