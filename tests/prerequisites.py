"""What a test needs from outside the project (a system tool, the third-party FMUs, a built
site): outside CI a missing prerequisite skips the test with its reason; with ``CI=true`` in
the environment (``.ci/run`` sets it, and installs every such tool) it fails the run, so CI
never passes on a quiet skip."""
import os

import pytest


def in_ci(environ=os.environ) -> bool:
    """Whether this is the CI run (``CI=true``)."""
    return environ.get("CI", "").lower() == "true"


def require(present, why, environ=os.environ):
    """``present`` if it is truthy; else skip with ``why``, or fail with it under CI."""
    if present:
        return present
    if in_ci(environ):
        pytest.fail(f"{why}; CI=true: .ci/run must provide it", pytrace=False)
    pytest.skip(why)
