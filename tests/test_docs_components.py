"""docs/components.md is current: generated from the library (every component a row, each
with counterparts written in docs/make_components_table.py)."""
import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def load_script():
    spec = importlib.util.spec_from_file_location("make_components_table",
                                                  ROOT / "docs" / "make_components_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_components_table_is_current_and_complete():
    mod = load_script()
    text = mod.table()          # raises SystemExit naming a component without counterparts
    assert (ROOT / "docs" / "components.md").read_text() == text, \
        "docs/components.md is stale: run python docs/make_components_table.py"
    names = mod.components()
    for name in ("Line", "Engine", "LimPID", "TimeTable", "Step", "Sine", "Pulse", "FirstOrder",
                 "SlewRateLimiter", "Limiter", "DeadZone", "Hose", "rotational.Spring"):
        assert name in names and f"| `{name}` |" in text


def test_a_component_without_counterparts_is_named(monkeypatch):
    mod = load_script()
    monkeypatch.delitem(mod.COUNTERPARTS, "Line")
    with pytest.raises(SystemExit, match="Line .* has no entry in COUNTERPARTS"):
        mod.table()
