"""Test-session checks."""
import os

import pytest


def pytest_configure(config):
    # where the compiled closed-loop engine is required (CI installs SUNDIALS), its tests must
    # run: a missing library is an error, not a quiet skip
    if os.environ.get("HYDROFLEX_REQUIRE_NATIVE"):
        from hydroflex.native import available
        ok, why = available()
        if not ok:
            raise pytest.UsageError(f"HYDROFLEX_REQUIRE_NATIVE is set but the native engine "
                                    f"is not available: {why}")
