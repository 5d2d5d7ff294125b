"""Large grids streamed in chunks: the same results as in memory, resumable, bounded."""

from __future__ import annotations

import collections
import shutil
import textwrap
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import xarray as xr

from granmix.cli import main
from granmix.errors import OutputError, SpecError
from granmix.sweep import open_results, parse_spec, run_sweep, store_path
from granmix.sweep import _grid as grid_module
from granmix.sweep._stream import regions, storage_chunks

from test_hostile import fake_simulate  # noqa: F401 - the engine of the DSMC points

ENGINE = "test_hostile:fake_simulate"

#: 2.4 x 10^5 points; chunks of CHUNK points cross the rows of every axis
SPEC = textwrap.dedent("""\
    [mixture]
    dim = 3
    [heating]
    noise = 1.0
    [axes]
    mass_ratio = {log = [1, 10, 400]}
    alpha = {linear = [0.5, 1.0, 300]}
    heating = ["white-noise", "free-cooling"]
    [compute]
    closures = ["gaussian", "sonine"]
    dsmc = {particles = 100, collisions = 4, seed = 3, points = [
        {mass_ratio = 1.0, alpha = 0.5}, {mass_ratio = 10.0, alpha = 1.0},
    ]}
    """)
CHUNK = 70_001


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    """The sweep of SPEC in memory (one chunk) and streamed (four chunks)."""
    spec = parse_spec(SPEC, source="big.toml")
    assert spec.n_points == 240_000 > CHUNK
    folder = tmp_path_factory.mktemp("stream")
    whole = run_sweep(spec, folder / "whole.nc", workers=1, engine=ENGINE,
                      _chunk=spec.n_points)
    # the same DSMC records (their wall-clock times too): the whole grid's store, copied
    shutil.copytree(store_path(folder / "whole.nc"), store_path(folder / "streamed.nc"))
    streamed = run_sweep(spec, folder / "streamed.nc", workers=1, engine=ENGINE,
                         _chunk=CHUNK)
    yield spec, folder, whole, streamed
    streamed.close()


def test_streamed_file_equals_the_in_memory_one(both):
    spec, folder, whole, streamed = both
    assert int(whole["dsmc_done"].sum()) == 4  # two points, both heatings
    xr.testing.assert_identical(open_results(folder / "streamed.nc"),
                                open_results(folder / "whole.nc"))
    xr.testing.assert_identical(streamed.load(), whole)
    # the theory was stored chunk by chunk, the variables have chunked storage
    stored = sorted(p.name for p in store_path(folder / "streamed.nc").glob("theory-*-*.npz"))
    assert len(stored) == 4 and stored[0] == f"theory-{spec.hash}-0-{CHUNK}.npz"
    with h5py.File(folder / "streamed.nc") as fh:
        assert fh["temperatures"].chunks is not None
        assert fh["temperatures"].shape == spec.shape + (2,)


def test_streamed_theory_is_the_point_by_point_theory(both):
    spec, folder, whole, streamed = both
    from granmix.sweep import Grid
    from granmix.theory import steady_state

    grid = Grid(spec)
    rng = np.random.default_rng(5)
    for index in rng.choice(spec.n_points, 4, replace=False):
        mixture, heating = grid.point(int(index))
        exact = steady_state(mixture, heating, closure="sonine")
        where = dict(zip(spec.dims, np.unravel_index(int(index), spec.shape)))
        got = streamed["sonine_temperature_ratio"].isel(where).values
        np.testing.assert_allclose(got, exact.temperature_ratio, rtol=1e-12)


def test_interrupted_stream_leaves_no_file_and_resumes(tmp_path, monkeypatch):
    spec = parse_spec(SPEC.replace("400]", "40]"), source="big.toml")  # 24000 points
    chunk = 5_003
    out = tmp_path / "r.nc"
    solved = collections.Counter()
    real = grid_module.Grid.theory_chunk

    def counted(self, indices):
        solved[int(indices[0])] += 1
        if len(solved) == 3 and stop[0]:
            raise KeyboardInterrupt
        return real(self, indices)

    stop = [True]
    monkeypatch.setattr(grid_module.Grid, "theory_chunk", counted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, out, workers=1, csv=True, engine=ENGINE, _chunk=chunk)
    assert not out.exists() and not out.with_suffix(".csv").exists()
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary files are gone too
    assert len(list(store_path(out).glob("theory-*-*.npz"))) == 2
    # a run killed with SIGKILL leaves its temporary file: the next run deletes it
    (tmp_path / ".r.nc.abcd1234.tmp").write_bytes(b"\0" * 100)
    stop[0] = False
    solved.clear()
    ds = run_sweep(spec, out, workers=1, csv=True, engine=ENGINE, _chunk=chunk)
    assert sorted(solved) == [2 * chunk, 3 * chunk, 4 * chunk]  # the first two were stored
    assert not list(tmp_path.glob(".*.tmp"))
    monkeypatch.setattr(grid_module.Grid, "theory_chunk", real)
    shutil.copytree(store_path(out), store_path(tmp_path / "w.nc"))  # the same DSMC records
    whole = run_sweep(spec, tmp_path / "w.nc", workers=1, csv=True, engine=ENGINE,
                      _chunk=spec.n_points)
    xr.testing.assert_identical(ds.load(), whole)
    ds.close()
    assert out.with_suffix(".csv").read_bytes() == (tmp_path / "w.csv").read_bytes()


SMALL = {
    # DSMC only, on a sub-grid
    "dsmc-only": """\
        [axes]
        mass_ratio = {log = [1, 10, 37]}
        alpha = {linear = [0.5, 1.0, 23]}
        [compute]
        theory = false
        dsmc = {particles = 100, collisions = 4, seed = 3, every = {mass_ratio = 9, alpha = 5}}
        """,
    # each point solved with the closure of its axis value
    "closure-axis": """\
        [axes]
        mass_ratio = {log = [1, 10, 37]}
        closure = ["gaussian", "sonine"]
        alpha = {linear = [0.5, 1.0, 23]}
        """,
}


@pytest.mark.parametrize("name", sorted(SMALL))
def test_small_grids_in_many_chunks(name, tmp_path):
    spec = parse_spec(textwrap.dedent(SMALL[name]), source=f"{name}.toml")
    whole = run_sweep(spec, tmp_path / "a.nc", workers=1, csv=True, engine=ENGINE,
                      _chunk=spec.n_points)
    shutil.copytree(store_path(tmp_path / "a.nc"), store_path(tmp_path / "b.nc"))
    streamed = run_sweep(spec, tmp_path / "b.nc", workers=1, csv=True, engine=ENGINE,
                         _chunk=97)
    xr.testing.assert_identical(streamed.load(), whole)
    streamed.close()
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_refused_when_the_disk_is_too_small(tmp_path, monkeypatch, capsys):
    from granmix import _atomic as atomic

    spec_path = tmp_path / "big.toml"
    spec_path.write_text(SPEC)
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(atomic.shutil, "disk_usage",
                        lambda path: usage._replace(free=10 * 2**20))
    with pytest.raises(OutputError, match="GiB of disk, more than the 0.00977 GiB free"):
        run_sweep(spec_path, tmp_path / "r.nc", workers=1, engine=ENGINE, _chunk=CHUNK)
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec_path), "--out", str(tmp_path / "r.nc"), "--csv", "-q"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("Error: out: r.nc, r.csv and the theory"), err
    assert f"GiB free in {tmp_path}" in err[0]
    assert not (tmp_path / "r.nc").exists()


def test_memory_refusal_is_only_for_what_cannot_fit(monkeypatch):
    # 10^8 points: streamed in far less than 1 GiB, though its results take 6 GiB
    huge = SimpleNamespace(n_species=2, n_points=10**8, dims=("mass_ratio", "alpha"),
                           closures=("gaussian",), dsmc=None)
    assert grid_module.stream_memory(huge) < 2**29 and grid_module.grid_memory(huge) > 6 * 2**30
    assert grid_module.stream_memory(huge) == grid_module.stream_memory(
        SimpleNamespace(**{**vars(huge), "n_points": 10**6}))  # independent of the grid
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(2**30))
    grid_module.check_grid_memory(huge)
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(50 * 2**20))  # not even one chunk fits
    big = "[axes]\nmass_ratio = {log = [1, 10, 10000]}\nalpha = {linear = [0.5, 1.0, 10000]}\n"
    with pytest.raises(SpecError, match="GiB of memory, more than the 0.0488 GiB") as info:
        parse_spec(big, source="big.toml")
    assert "big.toml" in str(info.value)


@pytest.mark.parametrize("shape", [(7,), (3, 5), (4, 1, 6), (2, 3, 4, 5)])
def test_regions_cover_a_flat_range_with_hyperslabs(shape):
    size = int(np.prod(shape))
    flat = np.arange(size).reshape(shape)
    rng = np.random.default_rng(len(shape))
    for _ in range(40):
        start, stop = sorted(rng.integers(0, size + 1, 2))
        got, at = [], start
        parts = regions(int(start), int(stop), shape)
        assert len(parts) <= max(1, 2 * len(shape) - 1)
        for a, b, index in parts:
            assert a == at and b > a
            got.extend(flat[index].reshape(-1).tolist())
            at = b
        assert at == stop or not parts
        assert got == list(range(start, stop))


def test_storage_chunks():
    assert storage_chunks((10_000, 10_000), (2,), points=2**16) == (6, 10_000, 2)
    assert storage_chunks((3, 10**6), (), points=2**16) == (1, 2**16)
    assert storage_chunks((5, 4), (2, 2), points=2**16) == (5, 4, 2, 2)


def test_open_results_lazily_and_plot_a_slice(both, tmp_path, monkeypatch):
    spec, folder, whole, streamed = both
    monkeypatch.setenv("GRANMIX_MEMORY_LIMIT", str(2**20))  # the file does not fit: lazy
    lazy = open_results(folder / "streamed.nc")
    assert not lazy["temperatures"].variable._in_memory
    lazy.close()
    out = tmp_path / "g.png"
    with pytest.raises(SystemExit) as info:
        main(["plot", str(folder / "streamed.nc"), "--x", "mass_ratio", "--hue", "heating",
              "--out", str(out)])
    assert info.value.code == 0
    assert out.stat().st_size > 0


def test_kill_9_while_streaming_then_resume(tmp_path):
    import subprocess
    import sys

    from test_sweep_resume import kill_when

    spec_path = tmp_path / "kill.toml"
    spec_path.write_text("[axes]\nmass_ratio = {log = [1, 10, 600]}\n"
                         "alpha = {linear = [0.5, 1.0, 500]}\n")  # 3 x 10^5: three chunks
    out = tmp_path / "kill.nc"
    command = [sys.executable, "-m", "granmix", "sweep", str(spec_path), "--out", str(out),
               "--csv", "--no-progress"]
    kill_when(command, lambda: len(list(store_path(out).glob("theory-*-*.npz"))) >= 1,
              poll=0.01)
    assert not out.exists() and not out.with_suffix(".csv").exists()
    stored = len(list(store_path(out).glob("theory-*-*.npz")))
    again = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{3 - stored} solved and {stored} read from the store" in again.stderr
    assert not list(tmp_path.glob(".*.tmp"))
    # the file holds the stored chunks, in order
    spec = parse_spec(spec_path.read_text())
    from granmix._records import read_arrays
    from granmix.sweep._stream import chunk_name

    ds = open_results(out)
    for a in range(0, spec.n_points, grid_module.CHUNK):
        b = min(a + grid_module.CHUNK, spec.n_points)
        chunk = read_arrays(store_path(out) / f"{chunk_name(spec, a, b)}.npz")
        np.testing.assert_array_equal(ds["temperatures"].values.reshape(-1, 2)[a:b],
                                      chunk["temperatures"])
    assert len(out.with_suffix(".csv").read_text().splitlines()) == spec.n_points + 1


def test_table_rows_are_those_of_the_csv_module():
    import csv
    import io

    from granmix.sweep._assemble import write_csv_rows

    text = np.array(["plain", "a, comma", 'a "quote"', "two\nlines", "cr\r", "", " space"])
    values = [np.arange(7), np.array([0.1, -0.0, np.nan, np.inf, -np.inf, 1e16, 5e-324]),
              np.array([True, False] * 3 + [True]), text, text.astype(object)]
    expected = io.StringIO()
    writer = csv.writer(expected, lineterminator="\n")
    writer.writerow(["i", "x", "ok", "u", "o"])
    for row in zip(*values):
        writer.writerow([int(row[0]), repr(float(row[1])), "true" if row[2] else "false",
                         str(row[3]), row[4]])
    got = io.StringIO()
    write_csv_rows(got, values, header=["i", "x", "ok", "u", "o"])
    assert got.getvalue() == expected.getvalue()
    empty = io.StringIO()
    write_csv_rows(empty, [np.arange(0), np.zeros(0)], header=["i", "x"])
    assert empty.getvalue() == "i,x\n"


def test_a_huge_grid_is_refused_for_its_disk_before_its_points_are_built(tmp_path, monkeypatch,
                                                                        capsys):
    # 10^10 points: building every point's mixture (the spec's validation) took hours
    # before the disk check refused the 557 GiB of output
    from granmix import _atomic as atomic

    spec_path = tmp_path / "huge.toml"
    spec_path.write_text("[mixture]\ndim = 3\n[heating]\nname = \"white-noise\"\n[axes]\n"
                         "alpha = {linear = [0.1, 0.9, 100000]}\n"
                         "mass_ratio = {log = [1, 10, 100000]}\n")
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(atomic.shutil, "disk_usage",
                        lambda path: usage._replace(free=10 * 2**30))

    def no_build(self):
        raise AssertionError("the points were built before the disk check")

    monkeypatch.setattr(grid_module.Grid, "validate", no_build)
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec_path), "--out", str(tmp_path / "r.nc"), "-q"])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("Error: out: r.nc and the theory chunks"), err
    assert not (tmp_path / "r.nc").exists()


def test_a_spec_parsed_without_validation_is_validated_by_the_run(tmp_path):
    text = ("[mixture]\ndim = 3\nchi = \"bmcsl\"\n[heating]\nname = \"white-noise\"\n"
            "[axes]\npacking = [0.3, 0.8]\n")
    with pytest.raises(SpecError, match="close packing"):
        parse_spec(text)
    spec = parse_spec(text, validate=False)
    assert not spec.validated and parse_spec("[axes]\nalpha = [0.9]\n").validated
    with pytest.raises(SpecError, match="close packing") as info:
        run_sweep(spec, tmp_path / "r.nc", workers=1)
    assert info.value.param == "packing"
    assert not (tmp_path / "r.nc").exists()
