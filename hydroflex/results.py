"""Result writers for the xarray Datasets that :func:`hydroflex.simulate` returns.

Every file is written to a temporary name beside it and renamed into place
(:func:`hydroflex.atomic.atomic_write`), so a failed write keeps an earlier result.
"""
from __future__ import annotations

import json
from pathlib import Path

import xarray as xr

from .atomic import atomic_write
from .core import ModelError

RESULT_SUFFIXES = (".csv", ".nc")


def output_names(ds: xr.Dataset) -> list[str]:
    """The model's declared outputs in a result (all data variables if none are declared)."""
    names = json.loads(ds.attrs.get("outputs", "[]"))
    return names or list(ds.data_vars)


def to_csv(ds: xr.Dataset, path, variables=None) -> Path:
    """CSV with a ``time`` column and one column per output (or per listed variable)."""
    path = Path(path)
    cols = list(variables) if variables else output_names(ds)
    frame = ds[cols].to_dataframe()
    with atomic_write(path) as tmp:
        frame.to_csv(tmp, float_format="%.10g")
    return path


def to_netcdf(ds: xr.Dataset, path) -> Path:
    """netCDF of the whole Dataset."""
    path = Path(path)
    with atomic_write(path) as tmp:
        ds.to_netcdf(tmp)
    return path


def check_format(path) -> Path:
    """The result format by the file's suffix (ValueError for any but .csv and .nc)."""
    path = Path(path)
    if path.suffix not in RESULT_SUFFIXES:
        raise ValueError(f"unknown result format {path.suffix!r}: use .csv or .nc")
    return path


def write(ds: xr.Dataset, path, variables=None) -> Path:
    """Write ``.csv`` (outputs) or ``.nc`` (everything) by the file's suffix."""
    path = check_format(path)
    if path.suffix == ".nc":
        return to_netcdf(ds, path)
    return to_csv(ds, path, variables)


def output_meta(model, names):
    """{name: (units, long_name)} and the simulate(variables=...) mode the outputs need."""
    decl = {n: (u, d or n) for n, u, d in model.outputs}
    inputs = {fv.path: (fv.unit, fv.doc or "input") for fv in model.inputs}
    variables = {fv.path: (fv.unit, fv.doc) for fv in model.variables}
    meta = {}
    for name in names:
        found = decl.get(name) or inputs.get(name) or variables.get(name)
        if found is None:
            raise ModelError(f"model {model.name!r} has no output, input or variable {name!r}; "
                             f"its outputs are {list(decl)}")
        meta[name] = found
    mode = "outputs" if all(n in decl or n in inputs for n in names) else "all"
    return meta, mode
