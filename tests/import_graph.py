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
    """Strongly connected components of more than one module, each sorted (the compiler's
    own Tarjan, :func:`hydroflex.graph.tarjan`, over the modules numbered)."""
    from hydroflex.graph import tarjan
    names = sorted(set(edges) | {w for ws in edges.values() for w in ws})
    number = {name: k for k, name in enumerate(names)}
    succ = [[number[w] for w in edges.get(name, ())] for name in names]
    return [sorted(names[k] for k in comp) for comp in tarjan(len(names), succ) if len(comp) > 1]
