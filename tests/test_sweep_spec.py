"""Sweep specs: parsing, grids, hashing, and errors that name the line and the parameter."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from granmix.cli import main
from granmix.sweep import Grid, SpecError, load_spec, parse_spec
from granmix.sweep._spec import find_line

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

GOOD = textwrap.dedent("""\
    title = "t"
    [mixture]
    dim = 3
    diameter_ratio = 1.0

    [heating]
    name = "white-noise"
    noise = 2.0

    [axes]
    mass_ratio = {log = [1, 10, 5]}
    alpha = [0.7, 0.8, 0.9]
    number_density_ratio = {linear = [0.5, 2.0, 4]}

    [compute]
    theory = true
    dsmc = {particles = 100, collisions = 5, seed = 3, every = 2}
    """)


def error_of(text, source="spec.toml"):
    with pytest.raises(SpecError) as info:
        parse_spec(text, source=source)
    return str(info.value)


def test_good_spec_grid():
    spec = parse_spec(GOOD, source="spec.toml")
    assert spec.dims == ("mass_ratio", "alpha", "number_density_ratio")
    assert spec.shape == (5, 3, 4)
    assert spec.n_points == 60
    mr = spec.axes[0].values
    assert mr[0] == 1.0 and mr[-1] == 10.0
    np.testing.assert_allclose(np.diff(np.log(mr)), np.log(10) / 4, rtol=1e-12)
    assert spec.axes[2].values == (0.5, 1.0, 1.5, 2.0)
    assert spec.fixed == {"dim": 3, "diameter_ratio": 1.0, "heating": "white-noise", "noise": 2.0}
    assert spec.dsmc.particles == 100 and spec.dsmc.seed == 3
    grid = Grid(spec)
    # every = 2 on every axis: 3 x 2 x 2 points
    assert len(grid.dsmc_indices()) == 12
    assert grid.coords(0) == {"mass_ratio": 1.0, "alpha": 0.7, "number_density_ratio": 0.5}
    assert grid.coords(59) == {"mass_ratio": 10.0, "alpha": 0.9, "number_density_ratio": 2.0}
    mixture, heating = grid.point(59)
    np.testing.assert_allclose(mixture.mass, [1.0, 10.0])
    np.testing.assert_allclose(mixture.number_density, [1.0, 2.0])
    np.testing.assert_allclose(mixture.restitution, 0.9)
    assert heating.noise == 2.0


def test_point_seeds_follow_the_run_layers_policy():
    import hashlib
    import json

    from granmix.sweep._grid import Grid
    from granmix.sweep._runner import dsmc_tasks
    from test_sweep import _old_spelling

    spec = parse_spec(GOOD)
    grid = Grid(spec)
    seeds = {t.label: t.seed for t in dsmc_tasks(spec, range(spec.n_points))}
    for i in (0, 7, 59):
        # independently: SHA-256 of {"case": {"sweep": inputs}, "seed": root seed}, 31 bits
        text = json.dumps({"case": {"sweep": _old_spelling(grid.inputs(i))}, "seed": 3},
                          sort_keys=True)
        expect = int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little") & 0x7FFFFFFF
        assert seeds[i] == expect
    assert len(set(seeds.values())) == spec.n_points
    # a point's seed depends on its parameters, not on its place in the grid
    (moved,) = dsmc_tasks(spec, [7])
    assert moved.seed == seeds[7]


def test_hash_ignores_layout_not_values():
    spec = parse_spec(GOOD)
    relaid = GOOD.replace("[mixture]", "# a comment\n[mixture]  # fixed").replace(" = ", "=")
    assert parse_spec(relaid).hash == spec.hash
    assert parse_spec(GOOD.replace('title = "t"', 'title = "other"')).hash == spec.hash
    assert parse_spec(GOOD.replace("noise = 2.0", "noise = 2.5")).hash != spec.hash


def line_of(text, needle):
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


@pytest.mark.parametrize("change, needle, param, words", [
    # unknown parameters, in each table
    (("diameter_ratio = 1.0", "diameter_ratio = 1.0\nsize_rato = 2"), "size_rato", "size_rato",
     "unknown parameter"),
    (("noise = 2.0", "noise = 2.0\nstrenght = 1"), "strenght", "strenght", "unknown parameter"),
    (("alpha = [0.7", "wobble = [1, 2]\nalpha = [0.7"), "wobble", "wobble", "unknown parameter"),
    (("seed = 3,", "seed = 3, colisions = 4,"), "dsmc = ", "colisions", "unknown DSMC setting"),
    # empty axes
    (("alpha = [0.7, 0.8, 0.9]", "alpha = []"), "alpha = []", "alpha", "empty"),
    (("[0.5, 2.0, 4]", "[0.5, 2.0, 0]"), "number_density_ratio", "number_density_ratio", "empty"),
    # out of range
    (("alpha = [0.7, 0.8, 0.9]", "alpha = [0.7, 1.2]"), "alpha = [0.7, 1.2]", "alpha",
     "must lie in [0, 1]"),
    (("diameter_ratio = 1.0", "diameter_ratio = 1.0\nalpha12 = -0.1"), "alpha12", "alpha12",
     "must lie in [0, 1]"),
    (("diameter_ratio = 1.0", "diameter_ratio = 0"), "diameter_ratio = 0", "diameter_ratio", "> 0"),
    (("{log = [1, 10, 5]}", "{log = [0, 10, 5]}"), "mass_ratio", "mass_ratio", "log axis"),
    # ranges whose ends or span are beyond the floats (TOML's inf, 1e400): numpy's
    # linspace and geomspace made NaN values with a RuntimeWarning
    (("{log = [1, 10, 5]}", "{log = [inf, 10, 5]}"), "mass_ratio", "mass_ratio",
     "finite start and stop"),
    (("[0.5, 2.0, 4]", "[0.5, 1e400, 4]"), "number_density_ratio", "number_density_ratio",
     "finite start and stop"),
    (("[0.5, 2.0, 4]", "[-1e308, 1e308, 4]"), "number_density_ratio", "number_density_ratio",
     "a finite distance apart"),
    (("dim = 3", "dim = 2.5"), "dim = 2.5", "dim", "integer"),
    (('name = "white-noise"', 'name = "shaking"'), 'name = "shaking"', "heating",
     "unknown mechanism"),
    (("seed = 3", "seed = -3"), "dsmc = ", "seed", ">= 0"),
    # structure
    (("diameter_ratio = 1.0", "diameter_ratio = 1.0\nalpha = 0.5"), "alpha = [0.7", "alpha",
     "both as an axis and as a fixed"),
    (("diameter_ratio = 1.0", "mass_ratio = 2.0"), "mass_ratio = {log", "mass_ratio",
     "both as an axis and as a fixed"),
    (("[0.7, 0.8, 0.9]", "[0.7, 0.8, 0.7]"), "alpha = [0.7", "alpha", "appears twice"),
    (("every = 2", "every = {beta = 2}"), "dsmc = ", "every", "not an axis"),
    (("diameter_ratio = 1.0", "diameter_ratio = 1.0\nmass = [1, 2, 3]\ndiameter = [1, 1]"),
     "diameter = [1, 1]", "diameter", "expected 3 values"),
])
def test_bad_spec_names_line_and_parameter(change, needle, param, words):
    old, new = change
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    msg = error_of(text)
    line = line_of(text, needle)
    assert msg.startswith(f"spec.toml:{line}: {param}: "), msg
    assert words in msg


def test_dsmc_inline_key_line_in_multiline_table():
    text = GOOD.replace("dsmc = {particles = 100, collisions = 5, seed = 3, every = 2}",
                        "[compute.dsmc]\nparticles = 100\ncollisions = 0\nseed = 3")
    msg = error_of(text)
    assert msg.startswith(f"spec.toml:{line_of(text, 'collisions = 0')}: collisions: ")


def test_close_packing_is_blamed_on_packing_line():
    text = GOOD.replace("diameter_ratio = 1.0", 'diameter_ratio = 1.0\nchi = "bmcsl"') \
        .replace("alpha = [0.7, 0.8, 0.9]", "alpha = [0.7, 0.8, 0.9]\npacking = [0.1, 0.8]")
    msg = error_of(text)
    assert msg.startswith(f"spec.toml:{line_of(text, 'packing = [0.1')}: packing: "), msg
    assert "close packing" in msg


def test_invalid_toml_gives_its_line():
    text = GOOD.replace("noise = 2.0", "noise = = 2.0")
    msg = error_of(text)
    assert msg.startswith(f"spec.toml:{line_of(text, 'noise = =')}: spec: invalid TOML")


def test_dsmc_points_must_be_on_the_grid_and_heating_supported():
    text = GOOD.replace("every = 2}", "points = [{alpha = 0.75}]}")
    assert "is not a value of the axis" in error_of(text)
    text = GOOD.replace('name = "white-noise"\nnoise = 2.0', 'name = "tracer"')
    msg = error_of(text)
    assert msg.startswith(f"spec.toml:{line_of(text, 'tracer')}: heating: DSMC runs"), msg
    # the theory alone may use it
    ok = text.replace(", every = 2}", "}").replace("dsmc = {", "# dsmc = {")
    assert parse_spec(ok).dsmc is None


def test_option_not_taken_by_heating():
    text = GOOD.replace("noise = 2.0", "temperature = 2.0")
    msg = error_of(text)
    assert msg.startswith(f"spec.toml:{line_of(text, 'temperature = 2.0')}: temperature: not an")


def test_find_line_handles_tables_and_dotted_keys():
    text = "a = 1\n[x]\nb = 2 # c = 3\n[x.y]\nc = {d = 1,\n  e = 2}\nx.f = 1\n"
    assert find_line(text, ("a",)) == 1
    assert find_line(text, ("x", "b")) == 3
    assert find_line(text, ("x", "y", "c", "e")) == 6
    assert find_line(text, ("x", "y", "x", "f")) == 7
    assert find_line(text, ("x", "c")) is None


def test_n_species_spec_and_species_axes():
    text = textwrap.dedent("""\
        [mixture]
        mass = [1, 2, 4]
        number_density = [1, 1, 0.5]
        alpha = 0.9
        [axes]
        mass3 = [4, 8]
        alpha13 = [0.8, 0.95]
        """)
    spec = parse_spec(text)
    mixture, _ = Grid(spec).point(3)
    np.testing.assert_allclose(mixture.mass, [1, 2, 8])
    assert mixture.restitution[0, 2] == mixture.restitution[2, 0] == 0.95
    assert mixture.restitution[0, 1] == 0.9
    msg = error_of(text.replace("mass3", "mass4"), source="n.toml")
    assert msg.startswith("n.toml:6: mass4: species 4 outside 1..3")


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
def test_examples_parse(path):
    spec = load_spec(path)
    assert spec.n_points > 1
    assert spec.dsmc is not None and len(Grid(spec).dsmc_indices()) > 0


def test_examples_exist():
    assert len(list(EXAMPLES.glob("*.toml"))) >= 2


def test_cli_bad_spec_is_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace("alpha = [0.7, 0.8, 0.9]", "alpha = [0.7, 1.5]"))
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(path), "--out", str(tmp_path / "r.nc")])
    assert info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert re.fullmatch(rf"Error: {re.escape(str(path))}:12: alpha: restitution coefficients "
                        r"must lie in \[0, 1\], got 1\.5", err), err
    assert not (tmp_path / "r.nc").exists()


def test_grid_arrays_equal_point_inputs():
    text = textwrap.dedent("""\
        [mixture]
        material_density_ratio = 2.0
        number_density = [1, 3]
        alpha = 0.9
        packing = 0.1
        chi = "boltzmann"
        [heating]
        name = "elastic-bath"
        [axes]
        diameter_ratio = {log = [1, 3, 3]}
        alpha12 = [0.7, 1.0]
        dim = [2, 3]
        temperature = [1.0, 2.0]
        """)
    spec = parse_spec(text)
    grid = Grid(spec)
    arrays = grid.arrays()
    groups = grid.groups()
    assert len(groups) == 4  # dim x temperature
    assert sorted(i for _, idx, _, _ in groups for i in idx) == list(range(spec.n_points))
    for i in range(spec.n_points):
        inp = grid.inputs(i)
        for key in ("mass", "diameter", "number_density", "alpha"):
            assert np.array_equal(arrays[key][i], np.asarray(inp[key])), (i, key)
        assert arrays["packing"][i] == inp["packing"]
    mixture, heating = grid.point(spec.n_points - 1)
    np.testing.assert_allclose(mixture.mass, [1.0, 2.0 * 27.0])
    assert heating.temperature == 2.0 and heating.bath == 1
    np.testing.assert_allclose(mixture.packing, 0.1)


def test_a_spec_that_is_no_regular_file_or_too_long_is_refused(tmp_path, monkeypatch):
    """granmix sweep /dev/zero read zeros until the kernel killed it for memory, and a
    FIFO blocked for ever; both are one line now, and so is a file past the size
    limit (read no further than it)."""
    import os

    from granmix.sweep import _spec

    os.mkfifo(tmp_path / "fifo")
    for target in ("/dev/zero", tmp_path / "fifo"):
        with pytest.raises(SpecError, match="not a regular file"):
            load_spec(target)
    monkeypatch.setattr(_spec, "MAX_SPEC_BYTES", 1000)
    (tmp_path / "long.toml").write_text(GOOD + "#" * 1000)
    with pytest.raises(SpecError, match="larger than"):
        load_spec(tmp_path / "long.toml")
    (tmp_path / "ok.toml").write_text(GOOD)
    assert load_spec(tmp_path / "ok.toml").hash == parse_spec(GOOD).hash
