"""Test-session checks."""
import os

import pytest
from thirdparty import check_thirdparty


def pytest_configure(config):
    # the FMUs of the tests are run on the host: Linux binaries only, unless a test asks for
    # another platform (hydroflex.fmi.platforms; tests/test_fmi_windows.py builds Windows ones)
    os.environ.setdefault("HYDROFLEX_FMU_PLATFORM", "linux")
    # where the compiled closed-loop engine is required (CI installs SUNDIALS), its tests must
    # run: a missing library is an error, not a quiet skip
    if os.environ.get("HYDROFLEX_REQUIRE_NATIVE"):
        from hydroflex.native import available
        ok, why = available()
        if not ok:
            raise pytest.UsageError(f"HYDROFLEX_REQUIRE_NATIVE is set but the native engine "
                                    f"is not available: {why}")


class ChunkCounter:
    """The sweep's ``run_chunk`` (as its executors call it) wrapped: ``computed`` lists the runs
    it computed, in order; after ``interrupt_after(n)`` a chunk that starts once ``n`` runs are
    done raises KeyboardInterrupt (an interrupted sweep) until ``resume()``."""

    def __init__(self, monkeypatch):
        import hydroflex.sweep.executors as executors
        self.real, self.computed, self.stop_after = executors.run_chunk, [], None
        monkeypatch.setattr(executors, "run_chunk", self)

    def interrupt_after(self, n):
        self.stop_after = n

    def resume(self):
        self.stop_after = None

    def __call__(self, model, s, rows, threads=1):
        if self.stop_after is not None and len(self.computed) >= self.stop_after:
            raise KeyboardInterrupt
        self.computed.extend(i for i, _ in rows)
        return self.real(model, s, rows, threads)


@pytest.fixture
def chunk_counter(monkeypatch):
    return ChunkCounter(monkeypatch)


@pytest.fixture(scope="session")
def thirdparty_fmus():
    """The third-party FMU folder; skips outside CI, fails with CI=true where it is missing."""
    return check_thirdparty()
