#!/usr/bin/env python3
"""Layering numbers of a package tree: module sizes, import cycles (module level and counting
imports inside functions), private names imported across modules, function-level imports,
functions over 80 lines and lines over 100 characters.

    python3 tools/layering.py hydroflex components        # a report
    python3 tools/layering.py --json hydroflex components # the same as JSON

The import analysis is :mod:`tests.import_graph` (the tests' cycle and private-name checks use
the same code)."""
import ast
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from import_graph import cycles, import_graph, modules  # noqa: E402

LONG_FUNCTION = 80
LONG_LINE = 100


def numbers(roots):
    mods = modules(roots)
    graph = import_graph(mods)
    sizes, late, late_internal, long_fns, long_lines = {}, 0, 0, [], 0
    for name, path in sorted(mods.items()):
        text = path.read_text(encoding="utf-8")
        sizes[name] = text.count("\n")
        long_lines += sum(len(line) > LONG_LINE for line in text.splitlines())
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > LONG_FUNCTION:
                    long_fns.append(f"{name}.{node.name} ({n} lines)")
                if not _inside_function(node, tree):
                    inner = [s for s in ast.walk(node) if s is not node
                             and isinstance(s, (ast.Import, ast.ImportFrom))]
                    late += len(inner)
                    late_internal += sum(_internal(s, name, path, mods) for s in inner)
    return {"module_lines": sizes,
            "module_level_cycles": cycles(graph.module_level),
            "cycles_with_function_imports": cycles(graph.everything),
            "private_imports": graph.private,
            "function_level_imports": late,
            "function_level_imports_of_the_package": late_internal,
            "functions_over_80_lines": long_fns,
            "lines_over_100_chars": long_lines}


def _internal(node, name, path, mods):
    """True for an import of one of the analysed modules."""
    if isinstance(node, ast.Import):
        return any(a.name in mods for a in node.names)
    return node.level > 0 or (node.module or "").split(".")[0] in {m.split(".")[0] for m in mods}


def _inside_function(node, tree, _cache={}):
    """True for a function nested in another (its imports are counted with the outer one)."""
    key = id(tree)
    if key not in _cache:
        nested = set()
        for f in ast.walk(tree):
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for g in ast.walk(f):
                    if g is not f and isinstance(g, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        nested.add(id(g))
        _cache[key] = nested
    return id(node) in _cache[key]


def main(argv):
    as_json = "--json" in argv
    roots = [a for a in argv if a != "--json"] or ["hydroflex", "components"]
    n = numbers(roots)
    if as_json:
        print(json.dumps(n, indent=1))
        return
    print("module sizes [lines], largest first:")
    for name, k in sorted(n["module_lines"].items(), key=lambda kv: -kv[1])[:15]:
        print(f"  {k:6d}  {name}")
    print(f"  total {sum(n['module_lines'].values())} lines in {len(n['module_lines'])} modules")
    for key in ("module_level_cycles", "cycles_with_function_imports"):
        print(f"{key.replace('_', ' ')}: {len(n[key])}")
        for c in n[key]:
            print("  " + " <-> ".join(c))
    print(f"private names imported across modules: {len(n['private_imports'])}")
    for p in n["private_imports"]:
        print("  " + p)
    print(f"function-level imports: {n['function_level_imports']} "
          f"({n['function_level_imports_of_the_package']} of the analysed packages)")
    print(f"functions over {LONG_FUNCTION} lines: {len(n['functions_over_80_lines'])}")
    for f in n["functions_over_80_lines"]:
        print("  " + f)
    print(f"lines over {LONG_LINE} characters: {n['lines_over_100_chars']}")


if __name__ == "__main__":
    main(sys.argv[1:])
