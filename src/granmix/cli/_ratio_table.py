"""``granmix ratio --table``: a CSV of parameter points in, one row of results per point out.

Reading and writing go through Arrow's C++ CSV reader and writer (pyarrow.csv), in
blocks; the theory runs in one :func:`~granmix.theory.steady_state` call per chunk of
rows that share their dimension, heating and pair-correlation model.

Input columns (any subset, any order; a UTF-8 byte-order mark is accepted):

* per species i = 1..N: ``mass<i>``, ``diameter<i>``, ``number_density<i>``
  (or the composition with ``packing``); the former ``m<i>``, ``sigma<i>``,
  ``n<i>`` are still read, with a deprecation warning;
* per pair i <= j: ``alpha<ij>`` (``alpha<ji>`` names the same pair; both
  at once are refused); ``alpha``: every pair, as ``--alpha 0.9``, with the
  ``alpha<ij>`` columns taking precedence for their pairs (``--alpha 0.9 12=0.8``);
* per point: the entries of :data:`POINT_COLUMNS` (``dim``, ``heating``,
  ``chi``, ``packing``, ``noise``, ``temperature``, ``bath``, ``tracer``,
  ``closure``: ``gaussian`` or a Sonine closure of :data:`granmix.theory.CLOSURES`).

N is the largest species number in the header (or of ``--mass``).  A column
not in the table, and an empty cell, take the command's option (``--mass``,
``--alpha``, ...; an empty ``packing`` means no packing fraction);
``--alpha`` has no default, so every pair needs a value or the option.

Refused with the line number, exit status 2: a row with fewer or more cells
than the header, a cell that is not a number, a duplicated or unknown
column, a row the mixture or heating refuses.  A row with no steady state is
written with NaN results, ``success`` false and the reason in ``message``; the
command then exits 1.

Output columns: the input columns, then :func:`result_columns` (every
temperature ``T<i>``, ``temperature_ratio`` = T1/T2, ``ratio<ij>`` = T_i/T_j
for every other pair i < j (the matrix's other half is the inverse), every
cooling rate ``zeta<i>``, every kurtosis ``a2_<i>`` (0 for the Gaussian closure),
then ``success`` and ``message``.  Each column is
one entry of a table below.
"""

from __future__ import annotations

import csv
import io
import os
import re
from dataclasses import dataclass

import numpy as np

from granmix._atomic import atomic_path, not_regular
from granmix.cli._options import (ALPHA_REQUIRED, CHI_CHOICES, HEATING_CHOICES,
                                 expand_multi, heating_from_options, parse_alpha, parse_floats)
from granmix.errors import OutputError, ParameterError
from granmix._labels import RENAMED, cli_option, renamed_key
from granmix._procs import check_fits
from granmix.mixture import PAIR_ARRAYS, Mixture
from granmix.theory import CLOSURES

__all__ = ["run_table", "read_table", "POINT_COLUMNS", "SPECIES_COLUMNS", "result_columns"]

#: per-species input columns: prefix -> (Mixture.create argument, CLI option)
SPECIES_COLUMNS = {name: (name, cli_option(name))
                   for name in ("mass", "diameter", "number_density")}
#: the former prefixes of SPECIES_COLUMNS, read for one more release
_FORMER = tuple(old for old, new in RENAMED.items() if new in SPECIES_COLUMNS)
_SPECIES = re.compile(rf"^({'|'.join(SPECIES_COLUMNS)})([1-9][0-9]*)$")
_PAIR = re.compile(r"^alpha([1-9])([1-9])$")


@dataclass(frozen=True)
class PointColumn:
    """One per-point input column: how to read a cell and which option it overrides."""

    kind: type          # float, int or str
    option: str         # the keyword of the command's defaults
    empty_ok: bool = False  # an empty cell means "not given" (None)


#: per-point input columns (one line each)
POINT_COLUMNS = {
    "dim": PointColumn(int, "dim"),
    "heating": PointColumn(str, "heating"),
    "chi": PointColumn(str, "chi"),
    "packing": PointColumn(float, "packing", empty_ok=True),
    "noise": PointColumn(float, "noise"),
    "temperature": PointColumn(float, "temperature"),
    "bath": PointColumn(int, "bath"),
    "tracer": PointColumn(int, "tracer"),
    "closure": PointColumn(str, "closure"),
}
#: rows solved in one vectorised call (bounds the solver's memory)
CHUNK_ROWS = 1 << 16
#: rows formatted as CSV text at a time (bounds the writer's memory)
WRITE_ROWS = 1 << 14
#: the per-point columns that select a group (one vectorised solve each)
_GROUP_BY = tuple(POINT_COLUMNS)


def result_columns(n: int) -> list[tuple[str, object]]:
    """Output columns after the inputs: (name, function of (SteadyState, species count))."""
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    cols = [(f"T{i + 1}", lambda r, i=i: r.temperatures[..., i]) for i in range(n)]
    cols += [("temperature_ratio", lambda r: np.where(r.success, r.temperature_ratio, np.nan))]
    cols += [(f"ratio{i + 1}{j + 1}", lambda r, i=i, j=j: _ratio(r, i, j)) for i, j in pairs
             if (i, j) != (0, 1)]
    cols += [(f"zeta{i + 1}", lambda r, i=i: np.where(r.success, r.cooling_rates[..., i],
                                                       np.nan)) for i in range(n)]
    cols += [(f"a2_{i + 1}", lambda r, i=i: np.where(r.success, r.a2[..., i], np.nan))
             for i in range(n)]
    return cols


def _ratio(res, i, j):
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        value = res.temperatures[..., i] / res.temperatures[..., j]
    return np.where(res.success, value, np.nan)


# ------------------------------------------------------------------ reading
def _header(path) -> list[str]:
    try:
        what = not_regular(path)
        if what is not None:
            # read more than once (header, blocks, the error path): not a pipe or device
            raise ParameterError("table", f"{path!r} is {what}, not a regular file (a pipe, "
                                          "device or folder cannot be read more than once; "
                                          "save the table to a file)")
        with open(path, encoding="utf-8-sig", newline="") as fh:
            first = fh.readline()
    except OSError as exc:
        raise ParameterError("table", f"cannot read {path!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ParameterError("table", f"{path} line 1: not UTF-8 text") from None
    if not first.strip():
        raise ParameterError("table", f"{path!r} is empty (a header row is needed)")
    header = [renamed_key(h.strip(), _FORMER, "table column")
              for h in next(csv.reader([first]))]
    seen = set()
    for name in header:
        if name in seen:
            raise ParameterError("table", f"{path} line 1: column {name!r} appears twice")
        seen.add(name)
        if not (name in POINT_COLUMNS or name == "alpha" or _SPECIES.match(name)
                or _PAIR.match(name)):
            raise ParameterError(
                "table", f"{path} line 1: unknown column {name!r}; allowed: "
                         f"{', '.join(p + '<i>' for p in SPECIES_COLUMNS)}, alpha, alpha<ij>, "
                         f"{', '.join(POINT_COLUMNS)}")
    pairs = {}
    for name in header:
        m = _PAIR.match(name)
        if m:
            key = tuple(sorted((int(m.group(1)), int(m.group(2)))))
            if key in pairs:
                raise ParameterError("table", f"{path} line 1: columns {pairs[key]!r} and "
                                              f"{name!r} name the same pair")
            pairs[key] = name
    return header


def read_table(path, header=None):
    """The table as (header, frame): ``frame`` has one column per header name (strings for
    ``heating`` and ``chi``, numbers otherwise) and a ``line`` per row (its line in the
    file).  Raises :class:`ParameterError` naming the line of the first malformed row.

    Read by Arrow's C++ CSV reader (:func:`pyarrow.csv.open_csv`) in blocks, numbers
    converted as they are read; a row with too few or too many cells is caught by the
    reader with its line number.  Where a number cell does not convert (spaces around it,
    or not a number) the cells are read again as text, trimmed and converted column by
    column, and a cell that is still not a number is located by :func:`_locate`."""
    import pyarrow as pa

    if header is None:
        header = _header(path)
    numeric = [h for h in header if POINT_COLUMNS.get(h, PointColumn(float, "")).kind is not str]
    try:
        table = _read_arrow(path, header, {h: pa.float64() if h in numeric else pa.string()
                                           for h in header})
    except pa.ArrowInvalid:
        table = None
    if table is None:
        # the error path only: pyarrow.compute imports slowly
        import pyarrow.compute as pc

        try:
            text = _read_arrow(path, header, {h: pa.string() for h in header})
        except pa.ArrowInvalid as exc:  # what text cells cannot hold either: one line
            raise ParameterError("table", f"{path}: not a CSV table Arrow can read ({exc})") \
                from None
        columns = []
        for name in header:
            cells = pc.utf8_trim_whitespace(text.column(name))
            cells = pc.if_else(pc.equal(cells, ""), pa.scalar(None, pa.string()), cells)
            if name in numeric:
                try:
                    cells = pc.cast(cells, pa.float64())
                except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                    raise ParameterError("table", _locate(path, header, exc)) from None
            columns.append(cells)
        del text
        table = pa.table(columns, names=header)
    # a cell that reads as NaN ("nan", "NaN") is not an empty cell: refused, not defaulted
    for name in numeric:
        column = _one_chunk(table.column(name))
        nan = np.isnan(_values(column, np.float64))
        if column.null_count and nan.any():
            nan &= ~_nulls(column)
        if nan.any():
            raise ParameterError("table", f"{path} line {int(np.argmax(nan)) + 2}: {name}: NaN "
                                          "is not a value (leave the cell empty to take the "
                                          "command's option)")
    # a blank line (or a row of empty cells) is no point
    blank = np.ones(table.num_rows, dtype=bool)
    frame = _Frame()
    for name in header:
        column = _one_chunk(table.column(name))
        blank &= _nulls(column)
        frame[name] = _numpy(column).astype(float if name in numeric else object, copy=False)
    del table
    frame["line"] = np.arange(2, len(blank) + 2)
    if blank.any():
        frame = frame.rows(~blank)
    return header, frame


def _one_chunk(column):
    """An Arrow column (a chunked array) as one array."""
    import pyarrow as pa

    if isinstance(column, pa.ChunkedArray):
        column = (column.chunk(0) if column.num_chunks == 1 else
                  pa.concat_arrays(column.chunks) if column.chunks else
                  pa.array([], column.type))
    return column


def _nulls(array):
    """Where the Arrow array ``array`` is null (an empty cell), from its validity bitmap:
    Arrow's own ``is_null`` imports pyarrow.compute, which imports slowly."""
    if array.null_count == 0:
        return np.zeros(len(array), dtype=bool)
    bits = np.frombuffer(array.buffers()[0], dtype=np.uint8)
    valid = np.unpackbits(bits, count=array.offset + len(array), bitorder="little")
    return valid[array.offset:] == 0


def _numpy(column):
    """An Arrow array (numbers or text) as a numpy array, an empty cell NaN or None;
    without pandas, which Arrow's own conversions import."""
    import pyarrow as pa

    column = _one_chunk(column)
    if pa.types.is_floating(column.type):
        values = _values(column, np.float64)
        if column.null_count:
            values = values.copy()
            values[_nulls(column)] = np.nan
        return values
    return np.array(column.to_pylist(), dtype=object)


def _values(array, dtype):
    """The values buffer of an Arrow array as a read-only numpy array (a view that keeps
    the buffer alive; a null's value is whatever the buffer holds)."""
    dtype = np.dtype(dtype)
    return np.frombuffer(array.buffers()[1], dtype=dtype, count=len(array),
                         offset=array.offset * dtype.itemsize)


class _Frame(dict):
    """The table's columns by name, each a numpy array (floats; text as objects, an empty
    cell None), all of one length: what the command needs of a data frame, without
    pandas."""

    def __len__(self):
        return len(self["line"])

    def rows(self, index):
        """The rows ``index`` (a slice: views) of every column."""
        return _Frame({name: column[index] for name, column in self.items()})


def _isna(column):
    """Where ``column`` (a numpy array) has an empty cell (NaN or None)."""
    if column.dtype.kind == "f":
        return np.isnan(column)
    return np.fromiter((_isnan(v) for v in column), dtype=bool, count=len(column))


def _read_arrow(path, header, types):
    """The rows of ``path`` after its header as an Arrow table of ``types`` (one per
    column, empty cells null); ParameterError for a short or long row (its line) or a
    file that is not UTF-8; ArrowInvalid where a cell does not convert."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    width = len(header)
    bad = []

    def invalid(row):
        bad.append((row.number, row.actual_columns))
        return "skip"

    try:
        # block by block, so that the parser's buffers stay small whatever the file's
        # length; the system allocator gives them back
        source = pa.OSFile(str(path), "r")
        reader = pacsv.open_csv(
            source, memory_pool=pa.system_memory_pool(),
            read_options=pacsv.ReadOptions(skip_rows=1, column_names=header, use_threads=False,
                                           block_size=1 << 20),
            parse_options=pacsv.ParseOptions(invalid_row_handler=invalid,
                                             ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types=types, strings_can_be_null=True, null_values=[""],
                quoted_strings_can_be_null=True))
        with source, reader:
            table = reader.read_all()  # one call without the GIL
        table = table.combine_chunks(memory_pool=pa.system_memory_pool())
    except pa.ArrowInvalid as exc:
        if "utf8" in str(exc).lower():
            raise ParameterError("table", f"{path}: not UTF-8 text") from None
        if "skip initial" in str(exc).lower():  # a header without a line end: no rows
            return pa.table({h: pa.array([], t) for h, t in types.items()})
        if not bad:
            raise
        table = None
    if bad:
        # the first short or long row (a blank line is a row of empty cells, not this)
        number, cells = bad[0]
        raise ParameterError("table", f"{path} line {number}: " + (
            f"more cells than the {width} columns of the header" if cells > width
            else f"{width} columns in the header, fewer cells in this row"))
    return table


def _locate(path, header, exc) -> str:
    """The first malformed row, found by the csv module (the error path only)."""
    numeric = {h for h in header if POINT_COLUMNS.get(h, PointColumn(float, "")).kind
               is not str}
    with open(path, encoding="utf-8-sig", newline="") as fh:
        reader = csv.reader(fh)
        next(reader)
        for number, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) > len(header):
                return (f"{path} line {number}: more cells than the {len(header)} columns "
                        "of the header")
            for name, cell in zip(header, row):
                cell = cell.strip()
                if name in numeric and cell:
                    try:
                        float(cell)
                    except ValueError:
                        return f"{path} line {number}: {name}: {cell!r} is not a number"
    return f"{path}: {exc}"


# ------------------------------------------------------------------ solving
def _species_count(header, defaults) -> int:
    n = 0
    for name in header:
        m = _SPECIES.match(name)
        if m:
            n = max(n, int(m.group(2)))
        m = _PAIR.match(name)
        if m:
            n = max(n, int(m.group(1)), int(m.group(2)))
    if defaults.get("mass"):
        n = max(n, len(parse_floats("mass", expand_multi(defaults["mass"]))))
    return max(n, 2)


def _species_default(option, values, n):
    if not values:
        return np.ones(n)
    parsed = parse_floats(option.lstrip("-"), expand_multi(values))
    if len(parsed) != n:
        raise ParameterError(option.lstrip("-"), f"{option} gives {len(parsed)} values, the "
                             f"table has {n} species (columns m1..m{n}); give {n} values or "
                             "the missing columns")
    return np.asarray(parsed)


def _inputs(header, frame, defaults, n):
    """Per-row arrays: mass, diameter, number_density (rows, N) and alpha (rows, N, N).

    Filled column by column in place: a column the table lacks takes the option's value
    directly (no NaN-filled column first), an empty cell (NaN) the same value."""
    rows = len(frame)
    arrays = {}
    for prefix, (arg, option) in SPECIES_COLUMNS.items():
        default = None
        out = np.empty((rows, n))
        for i in range(n):
            name = f"{prefix}{i + 1}"
            column = out[:, i]
            if name in frame:
                column[...] = frame[name]
                empty = np.isnan(column)
                if not empty.any():
                    continue
            else:
                empty = slice(None)
            if default is None:
                default = _species_default(option, defaults.get(arg), n)
            column[empty] = default[i]
        arrays[arg] = out
    alpha = np.empty((rows, n, n))
    base = None
    common = frame["alpha"] if "alpha" in frame else None  # every pair
    for i in range(n):
        for j in range(i, n):
            names = [f"alpha{i + 1}{j + 1}", f"alpha{j + 1}{i + 1}"]
            name = next((x for x in names if x in frame), None)
            value = alpha[:, i, j]
            if name is not None:
                value[...] = frame[name]
                if common is not None:  # the pair's empty cells take the row's alpha
                    hole = np.isnan(value)
                    if hole.any():
                        value[hole] = common[hole]
            elif common is not None:
                value[...] = common
            if name is not None or common is not None:
                empty = np.isnan(value)
                given = not empty.any()
            else:
                empty, given = slice(None), False
            if not given:
                if base is None:
                    if not defaults.get("alpha"):
                        columns = " and ".join(x for x in (name, "alpha" if common is not None
                                                           else None) if x)
                        where = (f"line {frame['line'][int(np.argmax(empty))]}: an empty "
                                 f"cell in column {columns}" if columns
                                 else f"no column alpha{i + 1}{j + 1} or alpha")
                        raise ParameterError("alpha", f"the table has {where}, and "
                                             + ALPHA_REQUIRED)
                    base = Mixture.create(np.ones(n), restitution=parse_alpha(
                        expand_multi(defaults["alpha"]), n)).restitution
                value[empty] = base[i, j]
            alpha[:, j, i] = value
    arrays["alpha"] = alpha
    return arrays


def _point_values(frame, defaults, path):
    """Per-point columns: an array per column of the table, the option's value otherwise."""
    out = {}
    for name, col in POINT_COLUMNS.items():
        if name in frame:
            values = frame[name].astype(object)
            empty = _isna(frame[name])
            if not col.empty_ok:
                values[empty] = defaults.get(col.option)
            if col.kind is int:
                values = values.astype(float)
                bad = ~np.isfinite(values) | (values != np.round(values))
                if bad.any():
                    k = int(np.argmax(bad))
                    raise ParameterError("table", f"{path} line {frame['line'][k]}: "
                                                  f"{name}: {float(values[k]):g} is not an integer")
        else:  # the same on every row: one value, not an array
            values = defaults.get(col.option)
        out[name] = values
    for name, choices in (("heating", HEATING_CHOICES), ("chi", CHI_CHOICES),
                          ("closure", tuple(CLOSURES))):
        if name not in frame:
            continue
        bad = np.fromiter((v not in choices for v in out[name]), dtype=bool,
                          count=len(out[name]))
        if bad.any():
            k = int(np.argmax(bad))
            raise ParameterError("table", f"{path} line {frame['line'][k]}: {name}: "
                                          f"{out[name][k]!r} is not one of {', '.join(choices)}")
    return out


def _group_keys(points, rows, present):
    """{per-point values: row indices}, one entry per distinct combination (grouped by the
    columns the table has; the others are the same on every row)."""
    if not present:
        key = tuple(None if _isnan(points[c]) else points[c] for c in _GROUP_BY)
        return {key: np.arange(rows)}
    import pandas as pd

    frame = pd.DataFrame({c: pd.array(points[c], dtype=object) for c in present})
    groups = frame.groupby(list(present), dropna=False, sort=False).indices
    out = {}
    for key, idx in groups.items():
        key = key if isinstance(key, tuple) else (key,)
        values = dict(zip(present, key))
        full = tuple(values[c] if c in values else points[c] for c in _GROUP_BY)
        out[tuple(None if _isnan(v) else v for v in full)] = idx
    return out


def _isnan(x) -> bool:
    return x is None or (isinstance(x, float) and x != x)


def _solve_group(key, index, arrays, lines, path):
    from granmix.theory import steady_state
    from granmix.theory._steady import check_heating

    spec = dict(zip(_GROUP_BY, key))
    # index None: every row of ``arrays``
    sub = arrays if index is None else {k: v[index] for k, v in arrays.items()}
    packing = spec["packing"]

    def build(rows):
        mass = sub["mass"][rows]
        return Mixture.create(mass, sub["diameter"][rows], sub["number_density"][rows],
                              sub["alpha"][rows], dim=int(spec["dim"]), correlation=spec["chi"],
                              packing=None if packing is None else np.full(len(mass), packing))

    everything = np.arange(len(sub["mass"]))
    try:
        mixture = build(slice(None))  # every row, as views (no copies)
    except ParameterError as exc:
        k = _first_bad(build, everything)
        raise ParameterError("table", f"{path} line {lines[k if index is None else index[k]]}: "
                                      f"{_row_error(build, k) or exc}") from None
    try:
        # the rows of a group share its heating: an error is the group's first row's
        heat = heating_from_options(spec["heating"], spec["noise"], spec["temperature"],
                                    int(spec["bath"]), int(spec["tracer"]), arrays["mass"].shape[1],
                                    refuse_unused=False)  # the options serve the rows that read them
        check_heating(mixture, heat)
    except ParameterError as exc:
        raise ParameterError("table", f"{path} line {lines[0 if index is None else index[0]]}: "
                                      f"{exc}") from None
    return steady_state(mixture, heat, closure=spec["closure"])


def _row_error(build, k) -> str:
    try:
        build(np.array([k]))
    except ParameterError as exc:
        return str(exc)
    return ""


def _first_bad(build, rows) -> int:
    """Index of the first row that the mixture refuses (bisection: log2(rows) builds)."""
    lo, hi = 0, len(rows)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            build(rows[lo:mid])
        except ParameterError:
            hi = mid
            continue
        lo = mid
    return lo


def run_table(path, out, as_json, defaults, *, force=False) -> bool:
    """Solve every row of the table ``path``; write the results to ``out`` (None: stdout).

    Returns whether every row has a steady state.  Raises
    :class:`ParameterError` (line number included) on a malformed table.

    The compiled solver is loaded in a thread while the table is read (Arrow reads
    without the GIL).  Where the rows are solved in their order (one group) and written
    as CSV to a file, each chunk's rows are formatted and written in threads while the
    next chunk is solved.
    """
    import pyarrow.csv  # noqa: F401 - before the loading thread: no import runs in both

    _quick_exit()
    header = _header(path)
    loading = _load_solver(header, defaults)
    try:
        return _run(path, header, out, as_json, defaults, force, loading)
    finally:
        loading.stop()


def _run(path, header, out, as_json, defaults, force, loading) -> bool:
    header, frame = read_table(path, header)
    n = _species_count(header, defaults)
    rows = len(frame)
    # sized before the first (N, N) thing is made: a ratio<ij> column per pair (a result
    # per row each, and its name), the pair matrices of one chunk of rows
    check_fits(n * n / 2.0 * (8.0 * rows + 200.0)
               + 8.0 * PAIR_ARRAYS * n * n * min(rows, CHUNK_ROWS), "table",
               f"{n} species ({n * (n - 1) // 2} ratio columns, {n}x{n} pair matrices) on "
               f"{rows} row(s)")
    points = _point_values(frame, defaults, path)
    lines = frame["line"]
    columns = result_columns(n)
    results = {name: np.full(rows, np.nan) for name, _ in columns}
    success = np.zeros(rows, dtype=bool)
    message = np.full(rows, "", dtype=object)
    present = [c for c in _GROUP_BY if c in frame]
    groups = _group_keys(points, rows, present)

    def solve(done):
        """Solve every chunk; ``done(start, stop)`` after rows start..stop-1 (in order)."""
        for key, group in groups.items():
            group = np.asarray(group)
            for start in range(0, len(group), CHUNK_ROWS):
                # in chunks: the solver's memory stays bounded whatever the table's length
                index = group[start:start + CHUNK_ROWS]
                if index[-1] - index[0] + 1 == len(index):  # consecutive rows: no copies
                    index = slice(int(index[0]), int(index[-1]) + 1)
                # the per-species and per-pair inputs of these rows only (bounded memory)
                arrays = _inputs(header, frame.rows(index), defaults, n)
                loading.join()  # the compiled solver is loaded (or its loading has failed)
                res = _solve_group(key, None, arrays, lines[index], path)
                for name, get in columns:
                    results[name][index] = get(res)
                success[index] = res.success
                message[index] = res.message
                done(*((index.start, index.stop) if isinstance(index, slice)
                       else (int(index[0]), int(index[-1]) + 1)))

    # the output's columns by reference (no copy of the table): inputs, results, verdict
    table = {h: frame[h] for h in header}
    table.update(results)
    table["success"] = success
    table["message"] = message
    ordered = len(groups) == 1 and np.array_equal(next(iter(groups.values())), np.arange(rows))
    blank = frozenset(header)  # an empty input cell is written back empty, not as nan
    if ordered and out is not None and not as_json:
        _write(table, out, as_json, force, solve, blank)
    else:
        solve(lambda start, stop: None)
        _write(table, out, as_json, force, blank=blank)
    return bool(success.all())


class _Loading:
    """The compiled two-species solver (numba, its threading layer and the kernel from
    numba's on-disk cache), loaded by a one-point solve in a thread: about half a second
    of Python (numba's compiler initialising) that runs while the main thread reads the
    table without the GIL.  :meth:`join` waits for it; :meth:`stop` (on the way out)
    skips the solve if it has not begun, then waits.  Nothing it raises escapes: the
    table's own solve reports whatever is wrong."""

    def __init__(self, closure=None):
        import threading

        self._skip = threading.Event()
        self._thread = None
        if closure is not None:
            self._thread = threading.Thread(target=self._load, args=(closure,),
                                            name="granmix-load-solver", daemon=True)
            self._thread.start()

    def _load(self, closure):
        try:
            _quiet_threads()
            if self._skip.is_set():
                return
            from granmix.heating import WhiteNoise
            from granmix.theory import steady_state

            # the batch axis and dtypes of a chunk's solve: the same compiled signature
            point = Mixture.create(np.ones((1, 2)), restitution=np.full((1, 2, 2), 0.5))
            steady_state(point, WhiteNoise(), closure=closure)
        except Exception:  # noqa: BLE001 - see the class's docstring
            pass

    def join(self):
        if self._thread is None:
            _quiet_threads()
        else:
            self._thread.join()

    def stop(self):
        self._skip.set()
        if self._thread is not None:
            self._thread.join()


def _load_solver(header, defaults) -> _Loading:
    """Start loading the solver where the table has two species (the compiled solver's
    case), with the command's closure (a Sonine closure loads its own kernel too)."""
    try:
        binary = _species_count(header, defaults) == 2
    except ParameterError:  # reported later, in the table's order of checks
        binary = False
    closure = defaults.get("closure") or "gaussian"
    return _Loading(closure if binary and closure in CLOSURES else None)


def _quick_exit():
    """At the interpreter's exit, move every object to the garbage collector's permanent
    generation (:func:`gc.freeze`): its last collections then skip the million objects of
    numba's compiler (0.15 s of a table's run).  Nothing changes before the exit; at the
    exit nothing is left to collect that matters (the output is closed and on disk)."""
    import atexit
    import gc

    atexit.unregister(gc.freeze)  # once, however often the command runs in one process
    atexit.register(gc.freeze)


def _quiet_threads():
    """Numba's workqueue threads for the compiled solver, unless NUMBA_THREADING_LAYER
    says otherwise: the command calls it from one thread, and idle workqueue threads
    sleep where OpenMP's spin on the core that the writer's threads need.  No effect
    once numba has started its threads."""
    import os

    if "NUMBA_THREADING_LAYER" not in os.environ:
        import numba

        numba.config.THREADING_LAYER = "workqueue"


def _ours(target) -> bool:
    """An existing output granmix may replace: empty, or a table with our result columns."""
    try:
        with open(target, encoding="utf-8", errors="replace") as fh:
            first = fh.readline()
    except OSError:
        return False
    return first.strip() == "" or ("success" in first and "message" in first
                                   and "T1" in first) or first.startswith("{")


def _write(table, out, as_json, force, solve=None, blank=frozenset()):
    """Write ``table``; with ``solve`` (CSV only), run it and write its rows as they come.
    ``blank``: the columns whose NaN cells are empty cells of the CSV (the inputs')."""
    if out is None:
        import click

        buf = io.StringIO()
        _dump(table, buf, as_json, blank=blank)
        click.echo(buf.getvalue(), nl=False)
        return
    with atomic_path(out, overwrite=_ours, force=force) as tmp:
        try:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                _dump(table, fh, as_json, solve, blank)
        except OSError as exc:
            raise OutputError("out", f"cannot write {out}: {exc.strerror}") from None


def _dump(table, fh, as_json, solve=None, blank=frozenset()):
    if as_json:
        import json

        import pandas as pd

        for record in pd.DataFrame(table).to_dict("records"):
            fh.write(json.dumps({k: _plain(v) for k, v in record.items()}) + "\n")
        return
    # the header by the csv module, the rows by Arrow's C++ writer: shortest round-trip
    # numbers, true/false, nan, a quoted text wherever it is text
    csv.writer(fh, lineterminator="\n").writerow(list(table))
    columns = {name: np.asarray(column) for name, column in table.items()}
    fh.flush()
    raw = fh.buffer if hasattr(fh, "buffer") else None
    sink = raw if raw is not None else fh
    if solve is None:
        _write_rows(columns, sink, [(0, len(columns["success"]))], blank)
    else:
        _stream(columns, sink, solve, blank)
    if raw is not None:
        raw.flush()


def _stream(columns, sink, solve, blank=frozenset()):
    """Run ``solve``, writing the rows it has finished in a thread as they come."""
    import queue
    from concurrent.futures import ThreadPoolExecutor

    ready = queue.SimpleQueue()
    with ThreadPoolExecutor(max_workers=1) as pool:
        writer = pool.submit(_write_rows, columns, sink, iter(ready.get, None), blank)
        try:
            solve(lambda start, stop: ready.put((start, stop)))
        finally:
            ready.put(None)
            writer.result()


def _arrow_rows(columns, start, stop, blank=frozenset()):
    """Rows start..stop-1 of ``columns`` as an Arrow table (text as a dictionary of its
    values, an empty cell (NaN) as an empty text; NaN in a number column of ``blank``
    as a null, which the CSV writer leaves empty), built from the arrays' buffers:
    :func:`pyarrow.array` imports pandas."""
    import pyarrow as pa

    arrays = []
    for name, column in columns.items():
        column = column[start:stop]
        if name in blank and column.dtype.kind == "f" and np.isnan(column).any():
            column = np.ascontiguousarray(column)
            valid = np.packbits(~np.isnan(column), bitorder="little")
            arrays.append(pa.Array.from_buffers(pa.from_numpy_dtype(column.dtype),
                                                len(column), [pa.py_buffer(valid),
                                                              pa.py_buffer(column)]))
            continue
        if column.dtype.kind == "b":
            arrays.append(_arrow(pa.bool_(), np.packbits(column, bitorder="little"),
                                 len(column)))
        elif column.dtype.kind in "iuf":
            column = np.ascontiguousarray(column)
            arrays.append(_arrow(pa.from_numpy_dtype(column.dtype), column, len(column)))
        else:
            arrays.append(_text(column))
    return pa.Table.from_arrays(arrays, names=list(columns))


def _arrow(kind, *buffers_and_length):
    """An Arrow array of type ``kind`` without nulls from numpy buffers and its length."""
    import pyarrow as pa

    *buffers, length = buffers_and_length
    return pa.Array.from_buffers(kind, length, [None] + [pa.py_buffer(b) for b in buffers])


def _text(column):
    """A numpy array of texts (None or NaN: an empty text) as an Arrow dictionary array."""
    import pyarrow as pa

    codes, texts = _codes(column)
    data = [t.encode("utf-8") for t in texts]
    offsets = np.zeros(len(data) + 1, dtype=np.int32)
    offsets[1:] = np.cumsum(np.array([len(d) for d in data], dtype=np.int64))
    values = _arrow(pa.string(), offsets, b"".join(data), len(data))
    return pa.DictionaryArray.from_arrays(_arrow(pa.int32(), codes, len(codes)), values)


#: distinct values that _codes finds by whole-array comparisons before going cell by cell
_FEW = 16


def _codes(column):
    """(codes, texts): ``column`` (a numpy array of objects) as indices into its distinct
    values' texts.  A few distinct values (a message, a heating) by comparing the whole
    column with each in turn, without a Python step per cell; cell by cell past _FEW of
    them or at a NaN (not equal to itself)."""
    codes = np.empty(len(column), dtype=np.int32)
    texts = []
    left = np.arange(len(column))
    while len(left) and len(texts) < _FEW:
        value = column[left[0]]
        same = np.asarray(column[left] == value, dtype=bool)
        if not same[0]:
            break
        codes[left[same]] = len(texts)
        texts.append(_cell(value))
        left = left[~same]
    if len(left):
        known = {}
        for k, value in zip(left.tolist(), column[left]):
            text = _cell(value)
            codes[k] = known.setdefault(text, len(texts) + len(known))
        texts += list(known)
    return codes, texts


def _cell(value) -> str:
    """The text of one cell of a text column (None or NaN: empty)."""
    return value if isinstance(value, str) else "" if _isnan(value) else str(value)


def _write_rows(columns, sink, ranges, blank=frozenset()):
    """The rows of ``columns`` in ``ranges`` (an iterable of (start, stop), in order) as
    CSV into ``sink`` (a binary or a text file), formatted by Arrow in blocks of
    WRITE_ROWS, two blocks at a time in threads (Arrow's formatting releases the GIL):
    the memory holds a few blocks of text, never the whole output."""
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    import pyarrow as pa
    import pyarrow.csv as pacsv

    options = pacsv.WriteOptions(include_header=False, quoting_style="needed")
    text = not hasattr(sink, "mode") or "b" not in getattr(sink, "mode", "")
    try:
        # jemalloc gives the blocks' memory back sooner (peak RSS ~30 MB lower at 10^6 rows)
        memory = pa.jemalloc_memory_pool()
    except NotImplementedError:
        memory = None

    def block(start, stop):
        out = pa.BufferOutputStream(memory_pool=memory)
        pacsv.write_csv(_arrow_rows(columns, start, stop, blank), out, options,
                        memory_pool=memory)
        return out.getvalue()

    def put(buf):
        sink.write(buf.to_pybytes().decode("utf-8") if text else memoryview(buf))
        syncer.wrote(buf.size)

    with _Syncer(sink) as syncer, ThreadPoolExecutor(max_workers=2) as pool:
        pending = deque()
        for first, last in ranges:
            for start in range(first, last, WRITE_ROWS):
                pending.append(pool.submit(block, start, min(last, start + WRITE_ROWS)))
                while len(pending) > 2:
                    put(pending.popleft().result())
        while pending:
            put(pending.popleft().result())


#: bytes written between two hand-overs of a file's data to the disk (_Syncer)
SYNC_BYTES = 1 << 25


class _Syncer:
    """Hands a file's data to the disk (``os.fdatasync``) in a thread every SYNC_BYTES
    written, while the rows after them are solved and formatted: the atomic writer's
    closing fsync then waits for the last few megabytes only, not for the whole table
    (about 0.3 s for 200 MB).  A sink without a file descriptor is left alone.  An error
    of the disk is raised by :meth:`wrote` or on leaving, as the writer's own."""

    def __init__(self, sink):
        import os
        import threading

        self._fd = None
        if hasattr(os, "fdatasync"):
            try:
                self._fd = sink.fileno()
            except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation included
                pass
        self._pending = 0
        self._asked = 0  # syncs asked for by wrote()
        self._error = None
        self._due = threading.Event()
        self._closed = False
        self._thread = None
        if self._fd is not None:
            self._thread = threading.Thread(target=self._run, name="granmix-sync",
                                            daemon=True)
            self._thread.start()

    def _run(self):
        import os

        done = 0
        while True:
            self._due.wait()
            self._due.clear()
            # a sync asked for before the writer closed is made even if the thread
            # wakes only after the close (else a disk error could go unreported here)
            if self._asked > done:
                done = self._asked
                try:
                    os.fdatasync(self._fd)
                except OSError as exc:
                    self._error = exc
                    return
            if self._closed:
                return

    def wrote(self, size):
        """``size`` more bytes written."""
        if self._error is not None:
            raise self._error
        self._pending += size
        if self._fd is not None and self._pending >= SYNC_BYTES:
            self._pending = 0
            self._asked += 1
            self._due.set()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._thread is not None:
            self._closed = True
            self._due.set()
            self._thread.join()
        if self._error is not None and exc[0] is None:
            raise self._error
        return False


def _plain(value):
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
