"""Result writers for the xarray Datasets that :func:`hydroflex.simulate` returns."""
from __future__ import annotations

import json
from pathlib import Path

import xarray as xr


def output_names(ds: xr.Dataset) -> list[str]:
    """The model's declared outputs in a result (all data variables if none are declared)."""
    names = json.loads(ds.attrs.get("outputs", "[]"))
    return names or list(ds.data_vars)


def to_csv(ds: xr.Dataset, path, variables=None) -> Path:
    """CSV with a ``time`` column and one column per output (or per listed variable)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = list(variables) if variables else output_names(ds)
    ds[cols].to_dataframe().to_csv(path, float_format="%.10g")
    return path


def write(ds: xr.Dataset, path, variables=None) -> Path:
    """Write ``.csv`` (outputs) or ``.nc`` (everything) by the file's suffix."""
    path = Path(path)
    if path.suffix == ".nc":
        path.parent.mkdir(parents=True, exist_ok=True)
        ds.to_netcdf(path)
        return path
    if path.suffix == ".csv":
        return to_csv(ds, path, variables)
    raise ValueError(f"unknown result format {path.suffix!r}: use .csv or .nc")
