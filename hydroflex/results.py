"""Result writers for the xarray Datasets that :func:`hydroflex.simulate` returns.

Every file is written to a temporary name beside it and renamed into place
(:func:`hydroflex.atomic.atomic_write`), so a failed write keeps an earlier result.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr

from .atomic import atomic_write
from .units import HALF_TURN, is_angle, wrap_angle

RESULT_SUFFIXES = (".csv", ".nc")


def output_names(ds: xr.Dataset) -> list[str]:
    """The model's declared outputs in a result (all data variables if none are declared)."""
    names = json.loads(ds.attrs.get("outputs", "[]"))
    return names or list(ds.data_vars)


def display(ds: xr.Dataset, breaks: bool = True) -> xr.Dataset:
    """A copy of ``ds`` for showing: every angle (units ``rad`` or ``deg``) wrapped into
    (-180, 180] and in degrees (``display(ds)["phi"].plot()``); where a wrapped angle jumps
    by more than half a turn between two samples, ``breaks`` puts a NaN so a plot does not
    draw the jump.  ``ds`` itself keeps the continuous angles (integrate, differentiate,
    count turns on it); the copy's angle variables say ``wrapped`` in their attrs."""
    out = ds.copy()
    for name, da in ds.data_vars.items():
        unit = da.attrs.get("units", "")
        if not is_angle(unit) or not np.issubdtype(da.dtype, np.floating):
            continue
        deg = da.values * (180.0 / HALF_TURN[unit])
        shown = wrap_angle(deg, "deg")
        if breaks and shown.ndim and "time" in da.dims:
            axis = da.dims.index("time")
            jump = np.abs(np.diff(shown, axis=axis)) > 180.0
            pad = [(0, 0)] * shown.ndim
            pad[axis] = (1, 0)
            shown = np.where(np.pad(jump, pad), np.nan, shown)
        out[name] = da.copy(data=shown)
        out[name].attrs.update(units="deg", wrapped="(-180, 180] deg, for display")
    return out


def to_csv(ds: xr.Dataset, path, variables=None) -> Path:
    """CSV with a ``time`` column and one column per output (or per listed variable)."""
    path = Path(path)
    cols = list(variables) if variables else output_names(ds)
    frame = ds[cols].to_dataframe()
    with atomic_write(path) as tmp:
        frame.to_csv(tmp, float_format="%.10g")
    return path


def to_netcdf(ds: xr.Dataset, path) -> Path:
    """netCDF of the whole Dataset.

    Written in the netCDF-3 (64-bit offset) format by xarray's scipy engine, which every
    netCDF reader opens (``xarray.open_dataset``, netCDF4, ncdump): a loader's thousand
    variables take about half a second where the HDF5-based netCDF-4 writer took about ten
    (HDF5 creates each variable slowly).  A Dataset netCDF-3 cannot hold (64-bit integers,
    strings in data) is written as netCDF-4."""
    path = Path(path)
    with atomic_write(path) as tmp:
        try:
            ds.to_netcdf(tmp, engine="scipy")
        except (TypeError, ValueError):
            ds.to_netcdf(tmp, engine="netcdf4")
    return path


def check_format(path) -> Path:
    """The result format by the file's suffix (ValueError for any but .csv and .nc)."""
    path = Path(path)
    if path.suffix not in RESULT_SUFFIXES:
        raise ValueError(f"unknown result format {path.suffix!r}: use .csv or .nc")
    return path


def write(ds: xr.Dataset, path, variables=None, everything=None) -> Path:
    """Write ``.csv`` or ``.nc`` by the file's suffix: the listed ``variables``, else the
    outputs (:func:`output_names`); ``everything`` (the default for ``.nc``): every variable
    of the Dataset (CSV: as many columns)."""
    path = check_format(path)
    if everything is None:
        everything = path.suffix == ".nc" and not variables
    cols = list(ds.data_vars) if everything else list(variables or output_names(ds))
    if path.suffix == ".nc":
        return to_netcdf(ds if everything else ds[cols], path)
    return to_csv(ds, path, cols)
