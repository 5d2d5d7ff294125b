"""Write the results of a large grid chunk by chunk: memory that does not grow with the grid.

A grid of more points than one chunk (:data:`granmix.sweep._grid.CHUNK`) is not
held in memory.  Its theory is solved one chunk at a time and each chunk is
stored in the sweep's store as ``theory-<hash>-<start>-<stop>.npz`` (so an
interrupted sweep resumes at the chunk it stopped in); then the netCDF file is
written with every variable created at the grid's full shape (chunked storage,
the attributes of :func:`granmix.sweep._assemble.assemble`) and filled chunk by
chunk (region writes with h5netcdf), and the CSV table is appended to in the
same order.  Both go to temporary files (:mod:`granmix._atomic`) that replace
their targets only when the last chunk is written.  The file reads back
(:func:`granmix.sweep.open_results`) as the Dataset the in-memory path would
have written, value for value.
"""

from __future__ import annotations

import contextlib
import time

from pathlib import Path

import numpy as np

from granmix._atomic import atomic_open, atomic_path
from granmix.sweep._grid import theory_shape_check
from granmix.sweep._assemble import (_coord, coordinates, csv_columns, global_attributes,
                                     point_variables, write_csv_rows)

__all__ = ["regions", "storage_chunks", "chunk_name", "chunk_check", "theory_chunks",
           "write_streamed", "disk_needs"]

#: grid points per HDF5 storage chunk of a streamed variable (before its species axes)
STORAGE_POINTS = 1 << 16


def regions(start: int, stop: int, shape: tuple) -> list:
    """The flat index range [start, stop) of a C-ordered array of ``shape`` as hyperslabs.

    Returns [(a, b, index)]: the flat range [a, b) is the region ``index`` (a tuple of
    slices, one per axis), the ranges consecutive and covering [start, stop); at most
    ``2 * len(shape) - 1`` of them.
    """
    if start >= stop:
        return []
    if not shape:
        return [(0, 1, ())]
    inner = int(np.prod(shape[1:], dtype=np.int64))
    i0, r0 = divmod(start, inner)
    i1, r1 = divmod(stop, inner)

    def within(row, lo, hi):
        return [(row * inner + a, row * inner + b, (slice(row, row + 1),) + index)
                for a, b, index in regions(lo, hi, shape[1:])]

    if i0 == i1:
        return within(i0, r0, r1)
    out = []
    if r0:
        out += within(i0, r0, inner)
        i0 += 1
    if i1 > i0:
        out.append((i0 * inner, i1 * inner,
                    (slice(i0, i1),) + tuple(slice(None) for _ in shape[1:])))
    if r1:
        out += within(i1, 0, r1)
    return out


def storage_chunks(shape: tuple, extra: tuple, points: int = STORAGE_POINTS) -> tuple:
    """HDF5 chunk shape of a variable over the grid ``shape`` (and species axes ``extra``):
    about ``points`` grid points, the trailing axes whole where they fit."""
    chunks = []
    left = max(1, int(points))
    for size in reversed(shape):
        take = max(1, min(int(size), left))
        chunks.append(take)
        left = max(1, left // take)
    return tuple(reversed(chunks)) + tuple(extra)


def chunk_name(spec, start: int, stop: int) -> str:
    """The store name of the theory of the points [start, stop)."""
    return f"theory-{spec.hash}-{start:d}-{stop:d}"


def chunk_check(spec, size: int):
    """The shapes the stored theory of a chunk of ``size`` points must have."""
    return theory_shape_check((size,), spec.n_species)


def theory_chunks(grid, store, chunk: int, say=None, progress: bool = False):
    """Yield (flat indices, theory arrays) of each chunk of the grid, in order: stored
    ones read back (a corrupt one with a RecordWarning, then solved again), the others
    solved and stored at once."""
    import sys

    from tqdm.auto import tqdm

    spec = grid.spec
    total = -(-spec.n_points // chunk)
    solved = 0
    start = time.perf_counter()
    bar = tqdm(total=total, unit="chunk", desc="theory chunks", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    try:
        for indices in grid.chunks(chunk):
            a, b = int(indices[0]), int(indices[-1]) + 1
            name = chunk_name(spec, a, b)
            arrays = store.load_arrays(name, chunk_check(spec, b - a))
            if arrays is None:
                arrays = grid.theory_chunk(indices)
                store.save_arrays(name, arrays)
                solved += 1
            bar.update(1)
            yield indices, arrays
    finally:
        bar.close()
    if say is not None:
        say(f"theory: {spec.n_points} points in {total} chunks, {solved} solved and "
            f"{total - solved} read from the store in {time.perf_counter() - start:.2f} s")
    store.log(f"theory {total} chunks {store.run_id}")
    _remove_other_chunks(spec, store, chunk)


def _remove_other_chunks(spec, store, chunk: int) -> None:
    """Delete the theory chunks of the spec stored with another chunk size (or the whole
    grid's theory, stored before the grid was streamed): they are never read again."""
    import re

    keep = {f"{chunk_name(spec, a, min(a + chunk, spec.n_points))}.npz"
            for a in range(0, spec.n_points, chunk)}
    pattern = re.compile(rf"^theory-{re.escape(spec.hash)}(-\d+-\d+)?\.npz$")
    for path in store.root.iterdir():
        if pattern.match(path.name) and path.name not in keep:
            path.unlink(missing_ok=True)


def _encoding(values, attrs):
    """(dtype, fill value, attributes) as xarray writes a variable of ``values``."""
    import h5py

    attrs = dict(attrs)
    fill = attrs.pop("_FillValue", None)
    kind = values.dtype.kind
    if kind == "b":
        return np.int8, None, {**attrs, "dtype": "bool"}
    if kind == "f":
        return values.dtype, np.nan if fill is None else fill, attrs
    if kind in "OUS":
        return h5py.string_dtype(), None, attrs
    return values.dtype, fill, attrs


def _encoded(values):
    if values.dtype.kind == "b":
        return values.astype(np.int8)
    if values.dtype.kind in "US":
        return values.astype(object)
    return values


class _NetcdfStream:
    """An h5netcdf file of the grid's full shape, filled one chunk at a time."""

    def __init__(self, path, spec):
        import h5netcdf

        self.spec = spec
        self.fh = h5netcdf.File(path, "w")
        coords = coordinates(spec)
        self.fh.dimensions = {name: len(values) for name, (_, values, _) in coords.items()}
        for name, (dim, values, attrs) in coords.items():
            dtype, fill, attrs = _encoding(values, attrs)
            var = self.fh.create_variable(name, (dim,), dtype, data=_encoded(values),
                                          fillvalue=fill)
            var.attrs.update(attrs)
        self.fh.attrs.update(global_attributes(spec))
        self.created = False

    def _create(self, variables):
        shape, dims = self.spec.shape, self.spec.dims
        for name, (extra, values, attrs) in variables.items():
            dtype, fill, attrs = _encoding(values, attrs)
            extra_sizes = values.shape[1:]
            var = self.fh.create_variable(name, dims + extra, dtype, fillvalue=fill,
                                          chunks=storage_chunks(shape, extra_sizes))
            var.attrs.update(attrs)
        self.created = True

    def write(self, indices, variables):
        if not self.created:
            self._create(variables)
        first = int(indices[0])
        for a, b, index in regions(first, int(indices[-1]) + 1, self.spec.shape):
            for name, (_, values, _) in variables.items():
                part = _encoded(values[a - first:b - first])
                region = tuple(len(range(*s.indices(n))) for s, n in zip(index, self.spec.shape))
                self.fh.variables[name][index] = part.reshape(region + values.shape[1:])

    def close(self):
        self.fh.close()


def write_streamed(spec, grid, store, points: dict, out, csv_path=None, *, chunk: int,
                   say=None, progress: bool = False) -> None:
    """Write the netCDF file ``out`` (and the CSV table ``csv_path``) of ``spec`` chunk by
    chunk: the theory of each chunk read from ``store`` or solved (and stored), the DSMC
    records ``points`` ({flat index: record}) of the points in it."""
    with contextlib.ExitStack() as stack:
        nc_tmp = stack.enter_context(atomic_path(out, param="out"))
        table = (None if csv_path is None
                 else stack.enter_context(atomic_open(csv_path, "w", newline="", param="csv")))
        netcdf = _NetcdfStream(nc_tmp, spec)
        stack.callback(netcdf.close)
        axes = [(a.name, _coord(a)) for a in spec.axes]
        if spec.theory:
            chunks = theory_chunks(grid, store, chunk, say, progress)
        else:
            chunks = ((indices, None) for indices in grid.chunks(chunk))
        header = True
        for indices, theory in chunks:
            variables = point_variables(spec, theory, points, indices)
            netcdf.write(indices, variables)
            if table is not None:
                where = np.unravel_index(indices, spec.shape) if spec.shape else ()
                columns, values = csv_columns(
                    indices, [(name, v[w]) for (name, v), w in zip(axes, where)],
                    [(name, values) for name, (_, values, _) in variables.items()])
                write_csv_rows(table, values, header=columns if header else None)
                header = False
            del variables, theory
        # the h5netcdf file is closed (ExitStack, last in first out) before it is renamed


def disk_needs(spec, chunk: int, root=None) -> dict:
    """Estimated bytes of each part a streamed sweep writes: {"store": the theory chunks not
    yet in the store folder ``root`` (None: all of them), "netcdf": the file, "csv": the
    table}."""
    n = spec.n_species
    closures = 1 if "closure" in spec.dims else len(spec.closures)
    floats = closures * (1 + 3 * n) if spec.theory else 0
    bools = closures if spec.theory else 0
    if spec.dsmc is not None:
        floats += 3 + 4 * n  # T1/T2, errors, timings; T_i, a2_i and their errors
        bools += 2
        ints = 1 + n * n  # seed, collision counts
    else:
        ints = 0
    per_point = 8 * floats + bools + 8 * ints + (16 if spec.dsmc is not None else 0)
    netcdf = float(spec.n_points) * per_point * 1.05 + 2**20
    cells = 1 + len(spec.dims)
    csv = float(spec.n_points) * (25 * (floats + cells + ints) + 6 * bools
                                  + (12 if spec.dsmc is not None else 0))
    missing = spec.n_points
    if root is not None and spec.theory:
        missing = 0
        for a in range(0, spec.n_points, chunk):
            b = min(a + chunk, spec.n_points)
            if not (Path(root) / f"{chunk_name(spec, a, b)}.npz").exists():
                missing += b - a
    theory = float(missing) * (8 * closures * (1 + 3 * n) + closures) * 1.05 if spec.theory else 0
    return {"store": theory, "netcdf": netcdf, "csv": csv}
