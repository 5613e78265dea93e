"""The README's example runs as written, and its Quick start matches .ci/run."""
import re
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]


def test_readme_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    namespace = {}
    with warnings.catch_warnings(record=True) as caught:   # the example runs clean
        warnings.simplefilter("always")
        exec(compile(code, "README.md", "exec"), namespace)
    assert [str(w.message) for w in caught] == []
    res, fast, eq = namespace["res"], namespace["fast"], namespace["eq"]
    assert float(fast["x"][200]) > float(res["x"][200])   # bigger orifice, faster lift
    # 'steady' init: full supply pressure in chamber A, lifting 500 kg against the spring:
    # (100e5 - P_ATM) * 2e-3 = 500 * 9.81 + 1e5 * (x - 0.1); nothing moves from there
    x_eq = 0.1 + ((100e5 - 101325.0) * 2e-3 - 500 * 9.81) / 1e5
    assert abs(float(eq["x"][0]) - x_eq) < 1e-9
    assert abs(float(eq["cylinder.p_a"][0]) - 100e5) < 1e-3
    assert abs(float(eq["x"][-1]) - x_eq) < 1e-9


def test_quick_start_has_two_commands_and_ci_runs_the_test_one():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Quick start\s+```\n(.*?)```", text, re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip()]
    assert len(commands) == 2
    assert commands[1] in (ROOT / ".ci" / "run").read_text()


def test_documentation_command_is_the_one_ci_builds():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Documentation\s+```\n(.*?)```", text, re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip()]
    assert len(commands) == 1
    assert commands[0] in (ROOT / ".ci" / "run").read_text()
    # the browse test reads the site where this command writes it
    assert commands[0].endswith("docs/_build/html")
