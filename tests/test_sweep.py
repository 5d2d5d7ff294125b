"""Sweeps: the grid's results equal point-by-point calls; outputs; store refusals."""

from __future__ import annotations

import csv
import hashlib
import json
import textwrap

import numpy as np
import pytest
import xarray as xr

from granmix import FreeCooling, Mixture, WhiteNoise
from granmix.cli import main
from granmix.dsmc import simulate
from granmix.sweep import (Grid, PointStore, StoreError, load_spec, open_results, parse_spec,
                           run_sweep, store_path)
from granmix.theory import steady_state

SPEC = textwrap.dedent("""\
    title = "small"
    [mixture]
    dim = 3
    number_density_ratio = 2.0

    [heating]
    noise = 1.0
    temperature = 1.0

    [axes]
    mass_ratio = [1.0, 3.0, 8.0]
    alpha = [0.8, 0.9]
    heating = ["white-noise", "free-cooling"]

    [compute]
    theory = true
    dsmc = {particles = 2000, collisions = 20, burn_in = 10, seed = 11, points = [
        {mass_ratio = 3.0, heating = "white-noise"},
        {mass_ratio = 8.0, alpha = 0.9},
    ]}
    """)

#: DSMC variables that are the physics (the rest are timings)
PHYSICS = ["dsmc_done", "dsmc_temperature_ratio", "dsmc_temperature_ratio_err",
           "dsmc_temperatures", "dsmc_temperatures_err", "dsmc_a2", "dsmc_a2_err",
           "dsmc_collision_counts", "dsmc_seed"]


def physics(ds):
    return ds[[v for v in ds.data_vars if not v.endswith(("wall_seconds", "per_second"))]]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "res.nc"
    spec = parse_spec(SPEC, source="small.toml")
    ds = run_sweep(spec, out, workers=1, csv=True)
    return spec, out, ds


def test_dataset_layout(small):
    spec, out, ds = small
    assert dict(ds.sizes) == {"mass_ratio": 3, "alpha": 2, "heating": 2, "species": 2,
                              "partner": 2}
    assert list(ds["heating"].values) == ["white-noise", "free-cooling"]
    for name in ["temperature_ratio", "temperatures", "theory_success"] + PHYSICS:
        assert name in ds
    assert ds.attrs["spec"] == SPEC
    assert ds.attrs["spec_hash"] == spec.hash
    assert ds.attrs["dsmc_seed"] == 11
    from granmix import __version__
    assert ds.attrs["granmix_version"] == __version__
    # 3 chosen + 2 at mass_ratio 8, alpha 0.9 (one of them white-noise, already chosen)
    assert int(ds["dsmc_done"].sum()) == 2 + 2 - 1 + 1
    assert np.isnan(ds["dsmc_temperature_ratio"].sel(mass_ratio=1.0)).all()
    assert (ds["dsmc_seed"].values[~ds["dsmc_done"].values] == -1).all()
    # the file holds the same
    xr.testing.assert_identical(open_results(out), ds)


def test_theory_equals_point_by_point(small):
    spec, _, ds = small
    for mr in (1.0, 3.0, 8.0):
        for alpha in (0.8, 0.9):
            mixture = Mixture.binary(mass_ratio=mr, number_density_ratio=2.0, restitution=alpha, dim=3)
            for name, heating in (("white-noise", WhiteNoise(1.0)),
                                  ("free-cooling", FreeCooling(1.0))):
                ref = steady_state(mixture, heating)
                got = ds.sel(mass_ratio=mr, alpha=alpha, heating=name)
                np.testing.assert_allclose(got["temperature_ratio"], ref.temperature_ratio,
                                           rtol=1e-12)
                np.testing.assert_allclose(got["temperatures"], ref.temperatures, rtol=1e-12)
                assert bool(got["theory_success"]) == bool(ref.success)


def _old_spelling(value):
    """``value`` with the keys renamed since granmix 0.1 in their former names (the
    spelling seeds hash)."""
    old = {"diameter_ratio": "size_ratio", "number_density_ratio": "density_ratio",
           "number_density": "density"}
    if isinstance(value, dict):
        return {old.get(k, k): _old_spelling(v) for k, v in value.items()}
    return value


def test_dsmc_equals_point_by_point_bit_for_bit(small):
    spec, _, ds = small
    grid = Grid(spec)
    indices = grid.dsmc_indices()
    assert len(indices) == 4
    for index in indices:
        c = grid.coords(index)
        mixture = Mixture.binary(mass_ratio=c["mass_ratio"], number_density_ratio=2.0,
                                 restitution=c["alpha"], dim=3)
        heating = WhiteNoise(1.0) if c["heating"] == "white-noise" else FreeCooling(1.0)
        # the run layer's seed policy: SHA-256 of the point and the root seed, 31 bits
        text = json.dumps({"case": {"sweep": _old_spelling(grid.inputs(index))}, "seed": 11},
                          sort_keys=True)
        seed = int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little") & 0x7FFFFFFF
        ref = simulate(mixture, heating, particles=2000, collisions=20, burn_in=10, seed=seed)
        got = ds.sel(c)
        assert int(got["dsmc_seed"]) == seed
        assert float(got["dsmc_temperature_ratio"]) == ref.temperature_ratio
        assert float(got["dsmc_temperature_ratio_err"]) == ref.temperature_ratio_err
        assert np.array_equal(got["dsmc_temperatures"].values, ref.temperatures)
        assert np.array_equal(got["dsmc_a2"].values, ref.a2)
        assert np.array_equal(got["dsmc_collision_counts"].values, ref.run.collision_counts)


def test_csv_flat_table(small):
    spec, out, ds = small
    with open(out.with_suffix(".csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == spec.n_points
    row = rows[3]  # flat C order: mass_ratio 1.0, alpha 0.9, free-cooling
    assert (row["mass_ratio"], row["alpha"], row["heating"]) == ("1.0", "0.9", "free-cooling")
    assert float(row["temperature_ratio"]) == float(
        ds["temperature_ratio"].sel(mass_ratio=1.0, alpha=0.9, heating="free-cooling"))
    assert {"temperatures_1", "temperatures_2", "dsmc_collision_counts_12"} <= set(row)


def test_rerun_computes_nothing_and_parallel_equals_serial(small, tmp_path):
    spec, out, ds = small
    before = PointStore(store_path(out), spec.hash).events()
    again = run_sweep(spec, out, workers=2)
    after = PointStore(store_path(out), spec.hash).events()
    assert [e for e in after if e.startswith(("stored", "theory"))] == \
        [e for e in before if e.startswith(("stored", "theory"))]
    xr.testing.assert_identical(again, ds)
    # the same spec on two local processes, from scratch: bit for bit
    par = run_sweep(spec, tmp_path / "par.nc", workers=2)
    xr.testing.assert_identical(physics(par), physics(ds))


def test_changed_spec_is_refused_unless_force(small, tmp_path, capsys):
    spec, out, ds = small
    changed = parse_spec(SPEC.replace("seed = 11", "seed = 12"), source="small.toml")
    with pytest.raises(StoreError, match="different spec.*--force"):
        run_sweep(changed, out, workers=1)
    # through the CLI: one line, exit 2
    path = tmp_path / "changed.toml"
    path.write_text(changed.text)
    target = tmp_path / "target.nc"
    run_sweep(spec, target, workers=1)
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--out", str(target), "--no-progress", "-q"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("Error: out: ") and "different spec" in err
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--out", str(target), "--force", "--no-progress", "-q"])
    assert info.value.code == 0
    fresh = open_results(target)
    assert fresh.attrs["spec_hash"] == changed.hash
    assert fresh.attrs["dsmc_seed"] == 12
    done = ds["dsmc_done"].values
    assert np.all(fresh["dsmc_seed"].values[done] != ds["dsmc_seed"].values[done])


def test_foreign_output_file_is_refused(tmp_path, capsys):
    """A user's file at OUT or at its CSV is refused before anything is made
    (no store folder beside it), as every writer refuses; --force replaces it."""
    from granmix.errors import OutputError

    spec = parse_spec(SPEC)
    out = tmp_path / "x.nc"
    out.write_text("not a netCDF file")
    with pytest.raises(OutputError, match="x.nc exists and was not written by granmix"):
        run_sweep(spec, out, workers=1)
    assert out.read_text() == "not a netCDF file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.nc"]
    # the CSV table: a user's table of that name is refused too, through the CLI
    path = tmp_path / "s.toml"
    path.write_text(SPEC)  # refused before its DSMC points run
    table = tmp_path / "y.csv"
    table.write_text("my,own\n1,2\n")
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--out", str(tmp_path / "y.nc"), "--csv", "-q",
              "--no-progress"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1
    assert err.startswith("Error: csv: ") and "--force" in err
    assert table.read_text() == "my,own\n1,2\n" and not (tmp_path / "y.nc").exists()
    ds = run_sweep(spec, out, workers=1, force=True)
    assert open_results(out).attrs["spec_hash"] == spec.hash == ds.attrs["spec_hash"]


def test_public_writers_refuse_a_users_file(small, tmp_path):
    from granmix.errors import OutputError
    from granmix.sweep import write_csv, write_netcdf

    _, _, ds = small
    for writer, name in ((write_netcdf, "mine.nc"), (write_csv, "mine.csv")):
        mine = tmp_path / name
        mine.write_text("my data")
        with pytest.raises(OutputError, match="was not written by granmix"):
            writer(ds, mine)
        assert mine.read_text() == "my data"
        writer(ds, mine, force=True)
        writer(ds, mine)  # granmix's own file now: replaced without force
    assert open_results(tmp_path / "mine.nc").attrs["spec_hash"] == ds.attrs["spec_hash"]
    assert (tmp_path / "mine.csv").read_text().startswith("index,")


def test_store_is_locked_while_a_sweep_writes(tmp_path):
    spec = parse_spec(SPEC)
    with PointStore.open(tmp_path / "r.nc", spec):
        with pytest.raises(StoreError, match="another granmix run"):
            PointStore.open(tmp_path / "r.nc", spec)
    PointStore.open(tmp_path / "r.nc", spec).close()


def test_theory_only_three_species_and_packing(tmp_path):
    text = textwrap.dedent("""\
        [mixture]
        mass = [1, 2, 4]
        chi = "bmcsl"
        alpha = 0.9
        [axes]
        packing = [0.05, 0.2]
        dim = [3]
        """)
    spec = parse_spec(text)
    ds = run_sweep(spec, tmp_path / "three.nc")
    assert ds["temperatures"].shape == (2, 1, 3)
    for i, phi in enumerate((0.05, 0.2)):
        mixture = Mixture.create([1, 2, 4], restitution=0.9, correlation="bmcsl", packing=phi)
        ref = steady_state(mixture, WhiteNoise(1.0))
        np.testing.assert_allclose(ds["temperatures"].values[i, 0], ref.temperatures,
                                   rtol=1e-9)
    assert "dsmc_temperature_ratio" not in ds


def test_same_material_example_reproduces_paper_numbers(tmp_path):
    """examples/sweep-same-material.toml, theory only: the values quoted in the paper."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "sweep-same-material.toml"
    text = path.read_text().replace("[compute.dsmc]", "[unused]")
    text = text[:text.index("[unused]")]
    spec = parse_spec(text, source=str(path))
    ds = run_sweep(spec, tmp_path / "sm.nc")
    gamma = ds["temperature_ratio"].sel(alpha=0.9, heating="white-noise")
    assert float(gamma.sel(diameter_ratio=2.0, method="nearest")) == pytest.approx(0.66, abs=0.01)
    assert float(gamma.sel(diameter_ratio=3.0)) == pytest.approx(0.38, abs=0.01)


def test_load_spec_reports_missing_file(tmp_path):
    with pytest.raises(Exception, match="cannot read"):
        load_spec(tmp_path / "nope.toml")
