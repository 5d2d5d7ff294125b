"""Assemble a sweep's stored points into an xarray Dataset; netCDF and CSV output.

Dimensions: one per axis (named as in the spec, coordinates the axis
values), ``species`` (1..N) and ``partner`` (1..N, for collision counts).
Theory variables: ``temperature_ratio``, ``temperatures``, ``cooling_rates``,
``theory_success`` (with a ``closure`` axis: ``a2`` too; with ``compute.closures``: ``a2``
and, for each closure after the first, ``<closure>_temperature_ratio``, ``_temperatures``, ``_a2``, ``_theory_success``).
DSMC variables (NaN / -1 where DSMC did not run):
``dsmc_done``, ``dsmc_temperature_ratio``, ``dsmc_temperature_ratio_err``,
``dsmc_temperatures``, ``dsmc_temperatures_err``, ``dsmc_a2``, ``dsmc_a2_err``,
``dsmc_collision_counts``, ``dsmc_wall_seconds``, ``dsmc_collisions_per_second``,
``dsmc_seed``.  Attributes: the spec (TOML text and canonical JSON), its
hash, the granmix version, the root seed and the run sizes.
"""

from __future__ import annotations

import csv as _csv
import io
import json
import os
import re
from pathlib import Path

import numpy as np
import xarray as xr

from granmix._atomic import atomic_open, atomic_path, not_regular
from granmix._labels import VOCABULARY
from granmix.sweep._spec import SweepSpec
from granmix.sweep._store import is_sweep_output, is_sweep_table

__all__ = ["assemble", "write_netcdf", "write_csv", "open_results", "CONVENTIONS",
           "FILL_INT", "coordinates", "global_attributes", "point_variables", "csv_columns",
           "write_csv_rows"]

#: global attribute naming the metadata conventions the file follows
CONVENTIONS = "CF-1.10"
#: ``units`` of the quantities in the spec's own units (k_B = 1), which CF's
#: dimensionless "1" stands for; the ``comment`` says what they are relative to
_SPEC_UNITS = ("in the spec's units: those in which its masses, diameters, densities, "
               "noise strength and temperatures are given (m1 = sigma1 = 1 unless set), "
               "k_B = 1")
_AXIS_NAMES = {
    "dim": "space dimension d",
    **{name: VOCABULARY[name].long_name for name in (
        "mass_ratio", "diameter_ratio", "number_density_ratio", "material_density_ratio",
        "noise")},
    "alpha": "restitution coefficient alpha",
    "chi": "pair correlation model",
    "packing": "packing fraction phi",
    "heating": "heating mechanism",
    "temperature": "bath or mixture temperature",
    "bath": "bath species number",
    "tracer": "tracer species number",
    "closure": "closure of the kinetic theory",
}
#: axes whose values are in the spec's units rather than pure numbers (besides the
#: per-species mass2, diameter3, number_density1, ...)
_DIMENSIONAL_AXES = ("noise", "temperature")


def _axis_attrs(axis) -> dict:
    """``long_name``, ``units`` (and ``comment``) of an axis coordinate."""
    name = axis.name
    m = re.match(r"^(mass|diameter|number_density)([0-9]+)$", name)
    pair = re.match(r"^alpha([0-9])([0-9])$", name)
    if m:
        long = {"mass": "mass m", "diameter": "diameter sigma",
                "number_density": "number density n"}[m.group(1)] + m.group(2)
    elif pair:
        long = f"restitution coefficient alpha{pair.group(1)}{pair.group(2)}"
    else:
        long = _AXIS_NAMES.get(name, name.replace("_", " "))
    attrs = {"long_name": long, "units": "1", "scale": axis.scale}
    if (m or name in _DIMENSIONAL_AXES) and not axis.categorical:
        attrs["comment"] = _SPEC_UNITS
    return attrs


def _var_attrs(long_name: str, units: str = "1", spec_units: bool = False) -> dict:
    attrs = {"long_name": long_name, "units": units}
    if spec_units:
        attrs["comment"] = _SPEC_UNITS
    return attrs


_DSMC_VARS = {
    # variable: (record field, per-species?, attributes)
    # variable: (record field, per-species?, long name)
    "dsmc_temperature_ratio": ("temperature_ratio", "", _var_attrs("T1/T2 from DSMC")),
    "dsmc_temperature_ratio_err": ("temperature_ratio_err", "",
                                   _var_attrs("standard error of T1/T2 (DSMC)")),
    "dsmc_temperatures": ("temperatures", "species",
                          _var_attrs("species temperatures from DSMC", spec_units=True)),
    "dsmc_temperatures_err": ("temperatures_err", "species",
                              _var_attrs("standard errors of the species temperatures (DSMC)",
                                         spec_units=True)),
    "dsmc_a2": ("a2", "species", _var_attrs("kurtosis coefficient a2 from DSMC")),
    "dsmc_a2_err": ("a2_err", "species", _var_attrs("standard error of a2 (DSMC)")),
    "dsmc_wall_seconds": ("wall_seconds", "", _var_attrs("wall-clock time of the run", "s")),
    "dsmc_collisions_per_second": ("collisions_per_second", "",
                                   _var_attrs("accepted collisions per second", "s-1")),
}
#: integer variables where DSMC did not run hold this, declared as their _FillValue
FILL_INT = -1
_INTEGER_VARS = ("dsmc_collision_counts", "dsmc_seed")


def _coord(axis):
    values = list(axis.values)
    if axis.categorical:
        return np.array(values, dtype=object)
    if all(isinstance(v, int) for v in values):
        return np.array(values, dtype=np.int64)
    return np.array(values, dtype=float)


def _closure_variables(spec, theory) -> dict:
    """The theory variables of the spec's closures after the first (name-prefixed), and
    the first closure's a2 where it is not the Gaussian one."""
    out = {}
    if "a2" in theory:
        out["a2"] = (("species",), theory["a2"],
                     _var_attrs("first-Sonine kurtosis a2 (0 for gaussian), closure along the "
                                "closure axis" if "closure" in spec.dims else
                                f"first-Sonine kurtosis a2, closure {spec.closures[0]}"))
    for closure in spec.closures[1:]:
        p = closure.replace("-", "_") + "_"
        what = f"kinetic theory, closure {closure}"
        out[p + "temperature_ratio"] = ((), theory[p + "temperature_ratio"],
                                        _var_attrs(f"T1/T2, {what}"))
        out[p + "temperatures"] = (("species",), theory[p + "temperatures"],
                                   _var_attrs(f"species temperatures, {what}",
                                                      spec_units=True))
        out[p + "a2"] = (("species",), theory[p + "a2"],
                         _var_attrs(f"first-Sonine kurtosis a2, {what}"))
        out[p + "theory_success"] = ((), theory[p + "theory_success"].astype(bool),
                                     _var_attrs(f"whether a steady state was found, {what}"))
    return out


def coordinates(spec: SweepSpec) -> dict:
    """{name: (dim, values, attributes)} of the Dataset's coordinates."""
    n = spec.n_species
    coords = {a.name: (a.name, _coord(a), _axis_attrs(a)) for a in spec.axes}
    coords["species"] = ("species", np.arange(1, n + 1), _var_attrs("species number"))
    if spec.dsmc is not None:
        coords["partner"] = ("partner", np.arange(1, n + 1),
                             _var_attrs("second species of a pair"))
    return coords


def global_attributes(spec: SweepSpec) -> dict:
    """The Dataset's attributes: the spec, its hash, the version, the DSMC run sizes."""
    from granmix import __version__

    attrs = {
        "Conventions": CONVENTIONS,
        "title": spec.data.get("title", "granmix sweep"),
        "source": f"granmix {__version__}",
        "spec": spec.text,
        "spec_json": spec.to_json(),
        "spec_hash": spec.hash,
        "spec_source": spec.source,
        "granmix_version": __version__,
        "axes": " ".join(spec.dims),
        "fixed_parameters": json.dumps(spec.fixed, sort_keys=True),
    }
    if spec.data.get("description"):
        attrs["description"] = spec.data["description"]
    if spec.dsmc is not None:
        d = spec.dsmc
        attrs.update(dsmc_seed=d.seed, dsmc_particles=d.particles, dsmc_collisions=d.collisions,
                     dsmc_seeds="per point: variable dsmc_seed, SHA-256 of the point's "
                                "parameters and dsmc_seed (granmix.runs.task_seed)")
        if d.burn_in is not None:
            attrs["dsmc_burn_in"] = d.burn_in
    return attrs


def point_variables(spec: SweepSpec, theory: dict | None, points: dict, indices) -> dict:
    """The data variables at the grid points ``indices`` (flat, sorted): {name: (extra
    dims, array of shape (P,) + extra, attributes)}, in the Dataset's order.

    theory : the theory arrays at ``indices`` (flat: (P,) or (P, N)), or None;
    points : {flat index: stored DSMC record} (those outside ``indices`` are ignored).
    """
    dims = spec.dims
    data = {}
    if theory is not None:
        data["temperature_ratio"] = ((), theory["temperature_ratio"],
                                     _var_attrs("T1/T2, kinetic theory" if "closure" in dims
                                                else "T1/T2, Gaussian kinetic theory"))
        data["temperatures"] = (("species",), theory["temperatures"],
                                _var_attrs("species temperatures, kinetic theory",
                                           spec_units=True))
        data["cooling_rates"] = (("species",), theory["cooling_rates"],
                                 _var_attrs("collisional cooling rates, kinetic theory",
                                            spec_units=True))
        data["theory_success"] = ((), theory["theory_success"].astype(bool),
                                  _var_attrs("whether a unique steady state was found"))
        data.update(_closure_variables(spec, theory))
    if spec.dsmc is not None:
        n = spec.n_species
        indices = np.asarray(indices, dtype=np.int64)
        size = len(indices)
        done = np.zeros(size, dtype=bool)
        seeds = np.full(size, FILL_INT, dtype=np.int64)
        counts = np.full((size, n, n), FILL_INT, dtype=np.int64)
        arrays = {name: np.full((size, n) if per else size, np.nan)
                  for name, (_, per, _) in _DSMC_VARS.items()}
        success = np.zeros(size, dtype=bool)
        message = np.full(size, "not run", dtype=object)
        for index, local in zip(*_positions(points, indices)):
            res = points[index]["result"]
            done[local] = True
            success[local] = bool(res.get("success", True))
            message[local] = str(res.get("message", ""))
            seeds[local] = points[index]["seed"]
            counts[local] = np.asarray(res["collision_counts"]).astype(np.int64).reshape(n, n)
            for name, (key, _, _) in _DSMC_VARS.items():
                arrays[name][local] = res[key]
        data["dsmc_done"] = ((), done, _var_attrs("whether DSMC ran here"))
        for name, (_, per, var_attrs) in _DSMC_VARS.items():
            data[name] = (("species",) if per else (), arrays[name], dict(var_attrs))
        # not run: the declared fill value (kept integer: 63-bit seeds are exact)
        data["dsmc_collision_counts"] = (
            ("species", "partner"), counts,
            {**_var_attrs("collisions per pair of species (DSMC)"), "_FillValue": FILL_INT})
        data["dsmc_success"] = ((), success,
                                _var_attrs("whether DSMC measured a stationary state (false: "
                                           "not run, still drifting, or no steady state)"))
        data["dsmc_message"] = ((), message.astype(str), _var_attrs("why DSMC succeeded or not"))
        data["dsmc_seed"] = ((), seeds, {**_var_attrs("seed of the point's DSMC run"),
                                         "_FillValue": FILL_INT})
    return data


def _positions(points, indices):
    """(flat indices of ``points`` among ``indices``, their positions in ``indices``)."""
    keys = np.fromiter((int(i) for i in points), dtype=np.int64, count=len(points))
    pos = np.searchsorted(indices, keys)
    inside = pos < len(indices)
    inside[inside] &= indices[pos[inside]] == keys[inside]
    return keys[inside].tolist(), pos[inside].tolist()


def assemble(spec: SweepSpec, theory: dict | None, points: dict) -> xr.Dataset:
    """The Dataset of ``spec`` from the theory arrays and the stored DSMC records."""
    if not isinstance(spec, SweepSpec):
        from granmix.errors import ParameterError

        raise ParameterError("spec", f"give a SweepSpec, got {type(spec).__name__}")
    shape, size = spec.shape, spec.n_points
    flat = None if theory is None else {
        key: np.asarray(v).reshape((size,) + np.shape(v)[len(shape):])
        for key, v in theory.items()}
    variables = point_variables(spec, flat, points, np.arange(size, dtype=np.int64))
    data = {name: (spec.dims + extra, values.reshape(shape + values.shape[1:]), attrs)
            for name, (extra, values, attrs) in variables.items()}
    return xr.Dataset(data, coords=coordinates(spec), attrs=global_attributes(spec))


def write_netcdf(ds: xr.Dataset, path, *, force: bool = False) -> None:
    """Write ``ds`` to ``path`` (h5netcdf) atomically.  An existing file that is
    no granmix sweep's netCDF is refused (OutputError) unless ``force``."""
    _check_dataset(ds)
    with atomic_path(path, param="path", overwrite=is_sweep_output, force=force) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")


def open_results(path, load: bool | None = None) -> xr.Dataset:
    """Read a sweep's netCDF file.

    load : True: into memory (the file is closed again); False: lazily (values are read
    when used; close the Dataset when done); None (default): into memory where its
    values take less than a quarter of the memory available
    (:func:`granmix._procs.available_memory`), lazily otherwise (a streamed grid of 10^8
    points: select a slice before using its values).
    """
    from granmix.errors import ParameterError

    if not isinstance(path, (str, Path)) and not hasattr(path, "__fspath__"):
        raise ParameterError("path", f"give the path of a sweep's netCDF file, got "
                                     f"{type(path).__name__}")
    if not os.fspath(path):  # Path("") is "." (the current folder)
        raise ParameterError("path", "is empty: give the path of a sweep's netCDF file")
    path = Path(path)
    try:
        what = not_regular(path)
    except FileNotFoundError:
        raise ParameterError("path", f"{path} does not exist") from None
    except OSError as exc:
        raise ParameterError("path", f"cannot read {path}: {exc.strerror or exc}") from None
    if what is not None:
        raise ParameterError("path", f"{path} is {what}, not a sweep's netCDF file")
    if load not in (None, True, False):
        raise ParameterError("load", f"must be True, False or None, got {load!r}")
    # the integer variables keep their fill value undecoded (as in :func:`assemble`):
    # xarray's masking would turn them into floats, and 63-bit seeds are not floats
    try:
        ds = xr.open_dataset(path, engine="h5netcdf",
                             mask_and_scale={name: False for name in _INTEGER_VARS})
    except (OSError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ParameterError("path", f"{path} is not a netCDF file granmix can read "
                                     f"({reason})") from None
    if load is None:
        from granmix._procs import available_memory

        limit = available_memory()
        load = limit is None or ds.nbytes < limit / 4
    if not load:
        return ds
    with ds:
        return ds.load()


def _check_dataset(ds) -> None:
    if not isinstance(ds, xr.Dataset):
        from granmix.errors import ParameterError

        raise ParameterError("ds", f"give an xarray.Dataset of a sweep, got {type(ds).__name__}")


def write_csv(ds: xr.Dataset, path, *, force: bool = False) -> None:
    """A flat table: one row per grid point, one column per axis and per value.

    Per-species variables give one column per species (``temperatures_1``,
    ...), collision counts one per pair (``dsmc_collision_counts_12``).  An
    existing file without a sweep table's header is refused (OutputError)
    unless ``force``.
    """
    _check_dataset(ds)
    dims = [d for d in ds.attrs.get("axes", "").split() if d]
    shape = tuple(ds.sizes[d] for d in dims)
    size = int(np.prod(shape, dtype=np.int64))
    grids = np.meshgrid(*[ds[d].values for d in dims], indexing="ij") if dims else []
    axes = [(d, g.reshape(size)) for d, g in zip(dims, grids)]
    variables = []
    for name, var in ds.data_vars.items():
        extra = [d for d in var.dims if d not in dims]
        arr = var.transpose(*dims, *extra).values.reshape((size,) + tuple(ds.sizes[d] for d in extra))
        variables.append((name, arr))
    columns, values = csv_columns(np.arange(size), axes, variables)
    with atomic_open(path, "w", newline="", param="path", overwrite=is_sweep_table,
                     force=force) as fh:
        write_csv_rows(fh, values, header=columns)


def csv_columns(index, axes, variables):
    """(column names, column arrays) of the table rows of the points ``index``.

    axes : [(axis name, its value at each point)]; variables : [(name, array (P,) + extra)]
    (per-species variables give one column per species, ``temperatures_1``, ...).
    """
    columns = ["index"] + [name for name, _ in axes]
    values = [index] + [v for _, v in axes]
    for name, arr in variables:
        if arr.ndim == 1:
            columns.append(name)
            values.append(arr)
        else:
            for idx in np.ndindex(*arr.shape[1:]):
                columns.append(f"{name}_" + "".join(str(i + 1) for i in idx))
                values.append(arr[(slice(None),) + idx])
    return columns, values


def write_csv_rows(fh, values, header=None) -> None:
    """Append the rows of the column arrays ``values`` (and the ``header`` first) to ``fh``,
    as :class:`csv.writer` writes them (lines ending in ``\\n``)."""
    if header is not None:
        _csv.writer(fh, lineterminator="\n").writerow(header)
    if len(values) and len(values[0]):
        fh.write("\n".join(map(",".join, zip(*[_cells(v) for v in values]))))
        fh.write("\n")


def _cells(arr) -> list:
    """The cells of a column as text: floats as ``repr`` writes them (``nan``, ``inf``),
    booleans ``true`` / ``false``, integers as they are, text quoted as :mod:`csv` quotes
    it."""
    arr = np.asarray(arr)
    if arr.dtype.kind == "b":
        return np.where(arr, "true", "false").tolist()
    if arr.dtype.kind == "f":
        return [repr(x) for x in arr.tolist()]
    if arr.dtype.kind in "iu":
        return [str(x) for x in arr.tolist()]
    quoted = {}
    for value in set(arr.tolist()):  # few distinct texts: an axis' values, DSMC messages
        buf = io.StringIO()
        _csv.writer(buf, lineterminator="\n").writerow([value, ""])  # "" : never alone
        quoted[value] = buf.getvalue()[:-2]
    return [quoted[value] for value in arr.tolist()]
