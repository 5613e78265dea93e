"""The package's layering, read from its source: no import cycle (imports inside functions
count: an import placed in a function to dodge a cycle is still a cycle) and no private name
imported across modules (a name another module needs is public in its home module)."""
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
