"""``granmix plot``: gamma against one axis, one curve per value of another."""

from __future__ import annotations

import pytest
from matplotlib.container import ErrorbarContainer

from granmix.cli import main
from granmix.figures._sweep_plot import plot_sweep
from granmix.sweep import open_results, parse_spec, run_sweep

from test_sweep import SPEC


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("plot") / "res.nc"
    run_sweep(parse_spec(SPEC, source="small.toml"), out, workers=1)
    return out


def run(args):
    with pytest.raises(SystemExit) as info:
        main(args)
    return info.value.code


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF")])
def test_cli_writes_png_and_pdf(results, tmp_path, suffix, magic):
    out = tmp_path / f"gamma{suffix}"
    assert run(["plot", str(results), "--x", "mass_ratio", "--hue", "alpha",
                "--sel", "heating=white-noise", "--out", str(out)]) == 0
    assert out.read_bytes().startswith(magic)


def test_default_output_next_to_results(results):
    assert run(["plot", str(results), "--x", "alpha", "--hue", "heating"]) == 0
    assert results.with_suffix(".png").stat().st_size > 1000


def test_curves_and_error_bars(results):
    ds = open_results(results)
    fig = plot_sweep(ds, "mass_ratio", "alpha", select={"heating": "white-noise"})
    ax = fig.axes[0]
    theory = [line for line in ax.get_lines() if len(line.get_xdata()) == 3]
    assert len(theory) == 2  # one curve per alpha
    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    # white noise DSMC ran at mass ratio 3 at both alphas and 8 at alpha = 0.9; the plot
    # draws the stationary ones (a short run at m2/m1 = 8 may still drift: not drawn)
    ok = ds["dsmc_success"].sel(heating="white-noise").values
    assert ok.sum() >= 1
    expected = sorted(int(n) for n in ok.sum(axis=0) if n)
    assert sorted(len(b.lines[0].get_xdata()) for b in bars) == expected
    assert "heating = white-noise" in ax.get_title()


def test_categorical_x_and_defaults(results):
    fig = plot_sweep(open_results(results), "heating", "mass_ratio")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["white-noise", "free-cooling"]
    assert "0.8" in ax.get_title()  # alpha held at its first value


@pytest.mark.parametrize("args, message", [
    (["--x", "beta"], "Error: x: 'beta' is not an axis of this sweep"),
    (["--x", "alpha", "--hue", "alpha"], "Error: hue: must be another axis than x"),
    (["--x", "alpha", "--sel", "mass_ratio=2.5"],
     "Error: sel: mass_ratio = 2.5 is not a value of the axis"),
    (["--x", "alpha", "--sel", "mass_ratio"], "Error: sel: 'mass_ratio': write AXIS=VALUE"),
    (["--x", "alpha", "--out", "x.gif"], "Error: out: x.gif: give a .png, .pdf or .svg"),
])
def test_cli_errors(results, capsys, args, message):
    assert run(["plot", str(results), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message), err
    assert err.count("\n") == 1


def test_missing_results_file(tmp_path, capsys):
    assert run(["plot", str(tmp_path / "none.nc"), "--x", "alpha"]) == 2
    assert capsys.readouterr().err.startswith("Error: results: ")


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_a_users_image_is_never_replaced(results, tmp_path, capsys, suffix):
    from granmix._atomic import is_our_figure

    mine = tmp_path / f"mine{suffix}"
    mine.write_bytes(b"my own figure")
    link = tmp_path / f"link{suffix}"
    link.symlink_to(mine)
    for target in (mine, link):
        assert run(["plot", str(results), "--x", "alpha", "--out", str(target)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "was not written by granmix" in err and "--force" in err
        assert mine.read_bytes() == b"my own figure" and link.is_symlink()
    # granmix's own figure (its mark in the metadata) is replaced without --force
    ours = tmp_path / f"ours{suffix}"
    assert run(["plot", str(results), "--x", "alpha", "--out", str(ours)]) == 0
    first = ours.read_bytes()
    assert is_our_figure(ours) and not is_our_figure(mine)
    assert run(["plot", str(results), "--x", "mass_ratio", "--out", str(ours)]) == 0
    assert ours.read_bytes() != first
    # --force replaces the user's file, through the symlink (the link stays)
    assert run(["plot", str(results), "--x", "alpha", "--out", str(link), "--force"]) == 0
    assert link.is_symlink() and is_our_figure(mine)
    assert run(["plot", str(results), "--x", "alpha", "--out", ""]) == 2
    assert "Error: Invalid value for '--out': give a path, got ''" in capsys.readouterr().err
