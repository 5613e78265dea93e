"""The package's layering, read from its source: no import cycle (imports inside functions
count: an import placed in a function to dodge a cycle is still a cycle) and no private name
imported across modules (a name another module needs is public in its home module)."""
import ast
from pathlib import Path

from import_graph import cycles, import_graph, modules

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = [ROOT / "hydroflex", ROOT / "components"]


def test_the_import_graph_sees_a_cycle_and_a_private_import(tmp_path):
    """The checker itself, on a package made to have both faults."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import f\n")
    (pkg / "b.py").write_text("def f():\n    from .c import _g\n")
    (pkg / "c.py").write_text("import pkg.a\n\ndef _g():\n    pass\n")
    g = import_graph(modules([pkg]))
    assert cycles(g.module_level) == []
    assert cycles(g.everything) == [["pkg.a", "pkg.b", "pkg.c"]]
    assert g.private == ["pkg.b <- pkg.c._g"]


def test_no_import_cycle_in_the_package():
    g = import_graph(modules(PACKAGES))
    assert "hydroflex.sweep.api" in g.everything          # the package is where we look
    assert cycles(g.everything) == []


def test_no_private_name_is_imported_across_modules():
    g = import_graph(modules(PACKAGES))
    assert g.private == []


MAX_MODULE_LINES = 700          # a module past ~600 lines usually holds two concerns
MAX_PASS_LINES = 400            # one compiler pass (hydroflex/compile/*.py)
MAX_CLASS_LINES = 200
COMPILE_PASSES = ["flatten", "aliases", "index", "states", "blt", "linear", "assemble"]


def _classes(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(tree)
            if isinstance(n, ast.ClassDef)]


def test_module_sizes():
    """No module over MAX_MODULE_LINES lines, no compiler module over MAX_PASS_LINES, no class
    in the compiler over MAX_CLASS_LINES."""
    mods = modules(PACKAGES)
    lines = {name: path.read_text(encoding="utf-8").count("\n") for name, path in mods.items()}
    assert [m for m, n in lines.items() if n > MAX_MODULE_LINES] == []
    compiler = {m: n for m, n in lines.items() if m.startswith("hydroflex.compile.")}
    assert {f"hydroflex.compile.{p}" for p in COMPILE_PASSES} <= set(compiler)
    assert [m for m, n in compiler.items() if n > MAX_PASS_LINES] == []
    big = [(m, c, n) for m, path in mods.items() if m.startswith("hydroflex.compile")
           for c, n in _classes(path) if n > MAX_CLASS_LINES]
    assert big == []


def test_each_compiler_pass_has_one_public_function():
    """A pass module defines one public function (its pass); its helpers are private."""
    for name in COMPILE_PASSES:
        path = ROOT / "hydroflex" / "compile" / f"{name}.py"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        public = [n.name for n in tree.body
                  if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and not n.name.startswith("_")]
        assert len(public) == 1, (name, public)
