"""The bench's Markdown report (``hydroflex bench --markdown``) carries the run's own figures:
each summary value is the result's number as formatted, a case not run leaves its rows out, and
a failure to write keeps the earlier report."""
import pytest

from hydroflex.bench import report


def _report(**closed_loop):
    cl = {"case": "closed_loop", "loader-prop.lift-tilt.wall_s": 0.0561,
          "loader-prop.lift-tilt.real_time_factor": 178.3, "loader-prop.lift-tilt.engine": "native",
          "loader-prop.lower.real_time_factor": 150.2,
          "goals": {"digital loader >= 100x": True, "compile under 10 s": False}, **closed_loop}
    return {"machine": {"python": "3.11", "casadi": "3.8", "cores": 2, "processor": "x86_64",
                        "platform": "Linux"},
            "quick": False, "results": [cl], "version": "0.1.0", "revision": "abc1234",
            "date": "2026-12-24"}


def test_summary_values_are_the_runs_own_numbers():
    rows = {label: text for _, label, text in report.summary_rows(_report()["results"])}
    assert rows["loader-prop + controller, lift-tilt 10 s, whole call"] == \
        "56.1 ms, RTF 178 (native)"
    # the range over the scenarios run, the CasADi engine's rows not among them
    assert rows["every scenario, loader-prop"] == "RTF 150-178 over 2 scenarios"
    # loader-digital's figures were not produced: its rows are left out, not filled in
    assert not any("loader-digital" in label for label in rows)


def test_markdown_names_the_source_and_the_goals(tmp_path):
    out = tmp_path / "bench.md"
    report.write_markdown(out, _report(), "hydroflex bench --markdown bench.md", 125.0, "TABLE")
    text = out.read_text()
    assert "source `abc1234`" in text and "2026-12-24" in text and "2.1 min" in text
    assert "| closed_loop | compile under 10 s | no |" in text
    assert "| closed_loop | digital loader >= 100x | yes |" in text
    assert "```\nTABLE\n```" in text


def test_a_failed_write_keeps_the_earlier_report(tmp_path):
    out = tmp_path / "bench.md"
    out.write_text("earlier")
    bad = _report()
    del bad["machine"]["casadi"]
    with pytest.raises(KeyError):
        report.write_markdown(out, bad, "cmd", 1.0, "")
    assert out.read_text() == "earlier"
    assert [p.name for p in tmp_path.iterdir()] == ["bench.md"]
