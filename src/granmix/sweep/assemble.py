"""Assemble a sweep's stored points into an xarray Dataset; netCDF and CSV output.

Dimensions: one per axis (named as in the spec, coordinates the axis
values), ``species`` (1..N) and ``partner`` (1..N, for collision counts).
Theory variables: ``temperature_ratio``, ``temperatures``, ``cooling_rates``,
``theory_success`` (with ``compute.closures``: ``a2`` and, for each closure after the
first, ``<closure>_temperature_ratio``, ``_temperatures``, ``_a2``, ``_theory_success``).
DSMC variables (NaN / -1 where DSMC did not run):
``dsmc_done``, ``dsmc_temperature_ratio``, ``dsmc_temperature_ratio_err``,
``dsmc_temperatures``, ``dsmc_temperatures_err``, ``dsmc_a2``, ``dsmc_a2_err``,
``dsmc_collisions``, ``dsmc_wall_seconds``, ``dsmc_collisions_per_second``,
``dsmc_seed``.  Attributes: the spec (TOML text and canonical JSON), its
hash, the granmix version, the root seed and the run sizes.
"""

from __future__ import annotations

import csv as _csv
import json
from pathlib import Path

import numpy as np
import xarray as xr

from granmix.atomic import atomic_path, atomic_write_text
from granmix.sweep.spec import SweepSpec

__all__ = ["assemble", "write_netcdf", "write_csv", "open_results"]

_DSMC_VARS = {
    # variable: (record field, per-species?, long name)
    "dsmc_temperature_ratio": ("temperature_ratio", "", "T1/T2 from DSMC"),
    "dsmc_temperature_ratio_err": ("temperature_ratio_err", "", "standard error of T1/T2 (DSMC)"),
    "dsmc_temperatures": ("temperatures", "species", "species temperatures from DSMC"),
    "dsmc_temperatures_err": ("temperatures_err", "species", "standard errors (DSMC)"),
    "dsmc_a2": ("a2", "species", "kurtosis coefficient a2 from DSMC"),
    "dsmc_a2_err": ("a2_err", "species", "standard error of a2 (DSMC)"),
    "dsmc_wall_seconds": ("wall_seconds", "", "wall-clock time of the run [s]"),
    "dsmc_collisions_per_second": ("collisions_per_second", "", "collisions per second"),
}


def _coord(axis):
    values = list(axis.values)
    if axis.categorical:
        return np.array(values, dtype=object)
    if all(isinstance(v, int) for v in values):
        return np.array(values, dtype=np.int64)
    return np.array(values, dtype=float)


def _closure_variables(spec, theory, dims) -> dict:
    """The theory variables of the spec's closures after the first (name-prefixed), and
    the first closure's a2 where it is not the Gaussian one."""
    out = {}
    if "a2" in theory:
        out["a2"] = (dims + ("species",), theory["a2"],
                     {"long_name": f"first-Sonine kurtosis a2, closure {spec.closures[0]}"})
    for closure in spec.closures[1:]:
        p = closure.replace("-", "_") + "_"
        what = f"kinetic theory, closure {closure}"
        out[p + "temperature_ratio"] = (dims, theory[p + "temperature_ratio"],
                                        {"long_name": f"T1/T2, {what}"})
        out[p + "temperatures"] = (dims + ("species",), theory[p + "temperatures"],
                                   {"long_name": f"species temperatures, {what}"})
        out[p + "a2"] = (dims + ("species",), theory[p + "a2"],
                         {"long_name": f"first-Sonine kurtosis a2, {what}"})
        out[p + "theory_success"] = (dims, theory[p + "theory_success"].astype(bool),
                                     {"long_name": f"whether a steady state was found, {what}"})
    return out


def assemble(spec: SweepSpec, theory: dict | None, points: dict) -> xr.Dataset:
    """The Dataset of ``spec`` from the theory arrays and the stored DSMC records."""
    from granmix import __version__

    dims = spec.dims
    shape = spec.shape
    n = spec.n_species
    coords = {a.name: (a.name, _coord(a), {"scale": a.scale}) for a in spec.axes}
    coords["species"] = ("species", np.arange(1, n + 1))
    data = {}
    if theory is not None:
        data["temperature_ratio"] = (dims, theory["temperature_ratio"],
                                     {"long_name": "T1/T2, Gaussian kinetic theory"})
        data["temperatures"] = (dims + ("species",), theory["temperatures"],
                                {"long_name": "species temperatures, kinetic theory"})
        data["cooling_rates"] = (dims + ("species",), theory["cooling_rates"],
                                 {"long_name": "collisional cooling rates, kinetic theory"})
        data["theory_success"] = (dims, theory["theory_success"].astype(bool),
                                  {"long_name": "whether a unique steady state was found"})
        data.update(_closure_variables(spec, theory, dims))
    attrs = {
        "title": spec.data.get("title", "granmix sweep"),
        "spec": spec.text,
        "spec_json": spec.to_json(),
        "spec_hash": spec.hash,
        "spec_source": spec.source,
        "granmix_version": __version__,
        "axes": " ".join(dims),
        "fixed_parameters": json.dumps(spec.fixed, sort_keys=True),
    }
    if spec.data.get("description"):
        attrs["description"] = spec.data["description"]
    if spec.dsmc is not None:
        coords["partner"] = ("partner", np.arange(1, n + 1))
        d = spec.dsmc
        attrs.update(dsmc_seed=d.seed, dsmc_particles=d.particles, dsmc_collisions=d.collisions,
                     dsmc_seeds="per point: variable dsmc_seed, child (point index) of "
                                "SeedSequence(dsmc_seed)")
        if d.burn_in is not None:
            attrs["dsmc_burn_in"] = d.burn_in
        size = spec.n_points
        done = np.zeros(size, dtype=bool)
        seeds = np.full(size, -1, dtype=np.int64)
        counts = np.full((size, n, n), -1, dtype=np.int64)
        arrays = {name: np.full((size, n) if per else size, np.nan)
                  for name, (_, per, _) in _DSMC_VARS.items()}
        for index, record in points.items():
            res = record["result"]
            done[index] = True
            seeds[index] = record["seed"]
            counts[index] = np.asarray(res["collisions"], dtype=np.int64).reshape(n, n)
            for name, (key, _, _) in _DSMC_VARS.items():
                arrays[name][index] = res[key]
        data["dsmc_done"] = (dims, done.reshape(shape), {"long_name": "whether DSMC ran here"})
        for name, (_, per, long) in _DSMC_VARS.items():
            extra = ("species",) if per else ()
            data[name] = (dims + extra, arrays[name].reshape(shape + ((n,) if per else ())),
                          {"long_name": long})
        data["dsmc_collisions"] = (dims + ("species", "partner"), counts.reshape(shape + (n, n)),
                                   {"long_name": "collisions per pair of species (DSMC)"})
        data["dsmc_seed"] = (dims, seeds.reshape(shape),
                             {"long_name": "seed of the point's DSMC run (-1: not run)"})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_netcdf(ds: xr.Dataset, path) -> None:
    """Write ``ds`` to ``path`` (h5netcdf) atomically."""
    path = Path(path)
    try:
        import h5py  # noqa: F401  (h5netcdf writes through h5py)
    except ImportError:
        raise RuntimeError("writing netCDF needs h5py: pip install 'h5netcdf[h5py]'") from None
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")


def open_results(path) -> xr.Dataset:
    """Read a sweep's netCDF file into memory (the file is closed again)."""
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


def write_csv(ds: xr.Dataset, path) -> None:
    """A flat table: one row per grid point, one column per axis and per value.

    Per-species variables give one column per species (``temperatures_1``,
    ...), collision counts one per pair (``dsmc_collisions_12``).
    """

    dims = [d for d in ds.attrs.get("axes", "").split() if d]
    shape = tuple(ds.sizes[d] for d in dims)
    columns, values = ["index"] + list(dims), []
    size = int(np.prod(shape, dtype=np.int64))
    grids = np.meshgrid(*[ds[d].values for d in dims], indexing="ij") if dims else []
    values.append(np.arange(size))
    values.extend(g.reshape(size) for g in grids)
    for name, var in ds.data_vars.items():
        extra = [d for d in var.dims if d not in dims]
        arr = var.transpose(*dims, *extra).values.reshape((size,) + tuple(ds.sizes[d] for d in extra))
        if not extra:
            columns.append(name)
            values.append(arr)
        else:
            for idx in np.ndindex(*arr.shape[1:]):
                columns.append(f"{name}_" + "".join(str(i + 1) for i in idx))
                values.append(arr[(slice(None),) + idx])
    import io

    buf = io.StringIO()
    writer = _csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in range(size):
        writer.writerow([_cell(v[row]) for v in values])
    atomic_write_text(path, buf.getvalue())


def _cell(x):
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (float, np.floating)):
        return repr(float(x)) if np.isfinite(x) else ("nan" if np.isnan(x) else repr(float(x)))
    if isinstance(x, (np.integer,)):
        return int(x)
    return x
