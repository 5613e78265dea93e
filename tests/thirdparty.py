"""The third-party (Dymola) FMUs beside the repository, for test_cosim.py and test_fmi_import.py.

``needs_thirdparty`` marks a test that reads them (the session fixture ``thirdparty_fmus`` in
conftest.py): outside CI a missing folder skips the test with its reason; with ``CI=true`` in
the environment it fails the run (CI has the folder, so a missing one is a broken set-up, never
a quiet skip).
"""
import os
from pathlib import Path

import pytest

from prerequisites import require

THIRDPARTY = Path(__file__).resolve().parents[1] / ".." / "shared" / "thirdparty-fmus"
needs_thirdparty = pytest.mark.usefixtures("thirdparty_fmus")


def check_thirdparty(folder=THIRDPARTY, environ=os.environ):
    """Skip (outside CI) or fail (``CI=true``) unless ``folder`` holds Controller.fmu."""
    if (Path(folder) / "Controller.fmu").exists():
        return Path(folder)
    return require(None, f"the third-party FMUs ({Path(folder).name}/Controller.fmu, "
                         f"../shared/thirdparty-fmus beside the repository) are missing", environ)
