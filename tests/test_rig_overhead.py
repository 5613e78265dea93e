"""The rig's simulate() fast paths (issue 15): the start fingerprint kept per structure count,
the Dataset built directly from the template. Cached = uncached, bit for bit; an edit after a
cached call gives the new result."""
import numpy as np
import pytest
import xarray as xr

import hydroflex
from hydroflex import results as R
from hydroflex.compile import start_fingerprint, start_instances
from hydroflex.core import ModelError


def test_start_edit_after_cached_call_is_seen():
    system = hydroflex.load_model("rig")
    model = hydroflex.compile_model(system)
    hydroflex.simulate(model, 0.1, 1e-3, variables="outputs")
    src = model.cache["source"]
    assert start_fingerprint(system, src["start_instances"]) == start_fingerprint(system)
    vi = src["start_instances"][0]
    vi.start = vi.start + 1e-3                  # a start edit without any structural change
    with pytest.raises(ModelError, match="compiled before its System changed"):
        model.sync()
    assert start_fingerprint(system, start_instances(system)) != src["starts"]


def test_parameter_edit_after_cached_call_gives_new_result():
    system = hydroflex.load_model("rig")
    model = hydroflex.compile_model(system)
    a = hydroflex.simulate(model, 0.5, 1e-3, variables="outputs")
    name = model.params[0].path
    src = model.cache["source"]
    src["params"][0].start = 2 * src["params"][0].start
    b = hydroflex.simulate(model, 0.5, 1e-3, variables="outputs")
    fresh = hydroflex.simulate(hydroflex.compile_model(hydroflex.load_model("rig")), 0.5, 1e-3,
                               variables="outputs", params={name: model.params[0].start})
    assert not all(np.array_equal(a[k].values, b[k].values) for k in ("x", "v", "p"))
    for k in ("x", "v", "p"):
        np.testing.assert_array_equal(b[k].values, fresh[k].values)


@pytest.mark.parametrize("everything", [True, False])
def test_template_copy_equals_xarray_copy(everything):
    model = hydroflex.compile_model(hydroflex.load_model("rig"))
    ds = hydroflex.simulate(model, 0.2, 1e-3, variables="all" if everything else "outputs")
    tmpl = R._template(model, ds.time.values, everything)
    data = {k: ds[k].values for k in ds.data_vars}
    fast = R.template_copy(tmpl, data)
    xr.testing.assert_identical(fast, tmpl.copy(deep=False, data=data))
    fast.time.attrs["edited"] = 1                # the copy's attrs are its own
    fast[next(iter(fast.data_vars))].attrs["edited"] = 1
    assert "edited" not in tmpl.time.attrs
    assert "edited" not in tmpl[next(iter(tmpl.data_vars))].attrs


def test_bounds_violation_found_past_a_nan():
    """The min/max shortcut of bounds_violations must not hide an excursion in a row that
    also holds a NaN (NaN min/max falls back to the element-wise test)."""
    model = hydroflex.compile_model(hydroflex.load_model("rig"))
    ds = hydroflex.simulate(model, 0.2, 1e-3)
    grid = ds.time.values
    p = model.param_values()
    V = [np.array(ds[fv.path].values, float) for fv in model.variables]
    assert R.bounds_violations(model, grid, V, p) == []
    lo, hi = R.variable_bounds(model, p)
    k = int(np.flatnonzero((lo > -np.inf) | (hi < np.inf))[0])
    V[k][3] = np.nan
    V[k][7] = lo[k] - 1.0 if lo[k] > -np.inf else hi[k] + 1.0
    found = R.bounds_violations(model, grid, V, p)
    assert [(f[0], f[1]) for f in found] == [(model.variables[k].path, grid[7])]
