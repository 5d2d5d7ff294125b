"""Command line: every heating reachable, DSMC next to the theory, velocity plots, colour bars."""

from __future__ import annotations

import json

import numpy as np
import pytest

from granmix.cli import main
from granmix.cli._options import HEATING_CHOICES
from granmix.heating import HEATINGS


def run(args, capsys):
    with pytest.raises(SystemExit) as info:
        main(args)
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


def ratio_json(args, capsys):
    code, out, err = run(["ratio", *args, "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


def test_every_library_heating_is_a_cli_choice():
    assert set(HEATING_CHOICES) == set(HEATINGS)


def test_gaussian_thermostat_gives_the_homogeneous_cooling_ratios(capsys):
    # the paper, end of section 2: the thermostat's steady ratios are those of free cooling
    common = ["--mass", "1", "3", "--alpha", "11=0.7", "22=0.9", "12=0.8", "--temperature", "2"]
    thermostat = ratio_json(common + ["--heating", "gaussian-thermostat"], capsys)
    cooling = ratio_json(common + ["--heating", "free-cooling"], capsys)
    assert thermostat["temperature_ratio"] == pytest.approx(cooling["temperature_ratio"],
                                                            rel=1e-12)
    # and it holds the mixture temperature n-weighted at --temperature
    assert np.mean(thermostat["temperatures"]) == pytest.approx(2.0, rel=1e-12)


def test_energy_input_of_white_noise_gives_white_noise(capsys):
    # white noise injects FT_i = m_i xi0^2: the same input given explicitly
    common = ["--mass", "1", "3.6", "--alpha", "0.85", "--dim", "2"]
    noise = ratio_json(common + ["--heating", "white-noise", "--noise", "0.5"], capsys)
    given = ratio_json(common + ["--heating", "energy-input", "--power", "0.5", "1.8"], capsys)
    np.testing.assert_allclose(given["temperatures"], noise["temperatures"], rtol=1e-12)


@pytest.mark.parametrize("args, message", [
    (["--heating", "energy-input"], "Error: power: --heating energy-input needs --power"),
    (["--heating", "energy-input", "--power", "1"], "Error: power: expected 2 values"),
    (["--heating", "energy-input", "--power", "1", "x"], "Error: power: 'x' is not a number"),
    (["--power", "1", "2"], "Error: power: --power goes with --heating energy-input"),
])
def test_power_errors_are_one_line(capsys, args, message):
    code, _, err = run(["ratio", "--mass", "1", "2", "--alpha", "0.9", *args], capsys)
    assert code == 2 and err.startswith(message) and err.count("\n") == 1, err


def test_dsmc_refuses_a_heating_it_does_not_simulate(capsys):
    code, _, err = run(["dsmc", "--alpha", "0.9", "--heating", "gaussian-thermostat", "--particles", "200",
                        "--collisions", "1", "-q"], capsys)
    assert code == 2 and err.startswith("Error: heating: DSMC supports") and err.count("\n") == 1


def test_dsmc_json_has_the_theory_and_z_scores(capsys):
    # a burn-in of 5 collisions per particle is short at alpha = 0.9 (the
    # temperatures relax over about 10): 3 of 12 seeds drift, 1 of 12 at 50
    code, out, err = run(["dsmc", "--mass", "1", "2", "--alpha", "0.9", "--particles", "3000",
                          "--collisions", "40", "--burn-in", "50", "--seed", "4", "-q",
                          "--json", "--no-series"], capsys)
    assert code == 0, err
    d = json.loads(out)
    th = d["theory"]
    from granmix import Mixture, WhiteNoise
    from granmix.theory import steady_state
    ref = steady_state(Mixture.binary(2.0, restitution=0.9), WhiteNoise())
    assert th["temperature_ratio"] == pytest.approx(ref.temperature_ratio, rel=1e-12)
    z = (d["temperature_ratio"] - th["temperature_ratio"]) / d["temperature_ratio_err"]
    assert th["z_temperature_ratio"] == pytest.approx(z, rel=1e-12)
    zt = (np.array(d["temperatures"]) - ref.temperatures) / np.array(d["temperatures_err"])
    np.testing.assert_allclose(th["z_temperatures"], zt, rtol=1e-12)
    # at alpha = 0.9 the Gaussian theory is accurate far below these error bars
    assert abs(z) < 5 and np.all(np.abs(zt) < 5)
    assert th["success"] is True


def test_dsmc_text_output_and_velocity_plot(capsys, tmp_path):
    png = tmp_path / "v.png"
    code, out, err = run(["dsmc", "--mass", "1", "2", "--alpha", "0.9", "--particles", "2000",
                          "--collisions", "20", "--burn-in", "30", "--plot", str(png)], capsys)
    assert code == 0, err
    assert "theory" in out and "z = " in out
    assert png.read_bytes().startswith(b"\x89PNG")
    assert f"wrote {png}" in err


def test_dsmc_free_cooling_rate_against_the_theory(capsys):
    code, out, err = run(["dsmc", "--mass", "1", "2", "--alpha", "0.9", "--heating",
                          "free-cooling", "--particles", "3000", "--collisions", "40",
                          "--burn-in", "5", "-q", "--json", "--no-series"], capsys)
    assert code == 0, err
    d = json.loads(out)
    from granmix import FreeCooling, Mixture
    from granmix.theory import steady_state
    ref = steady_state(Mixture.binary(2.0, restitution=0.9), FreeCooling())
    th = d["theory"]
    assert th["cooling_rate"] == pytest.approx(float(ref.cooling_rate), rel=1e-12)
    z = (d["cooling_rate"] - th["cooling_rate"]) / d["cooling_rate_err"]
    assert th["z_cooling_rate"] == pytest.approx(z, rel=1e-12)
    # the Gaussian zeta misses the Sonine factor (1 + 3 a2/16): a few 1e-3, docs/dsmc.md
    assert abs(d["cooling_rate"] / th["cooling_rate"] - 1) < 0.01


def test_dsmc_elastic_bath_against_the_theory(capsys):
    code, out, err = run(["dsmc", "--mass", "1", "2", "--alpha", "1", "11=0.8", "--heating",
                          "elastic-bath", "--particles", "2000", "--collisions", "10",
                          "--burn-in", "2", "-q", "--json", "--no-series"], capsys)
    assert code == 0, err
    th = json.loads(out)["theory"]
    assert th["temperatures"][1] == 1.0  # the bath is held at --temperature
    assert all(abs(z) < 5 for z in th["z_temperatures"])


def test_dsmc_plot_name_is_checked_before_running(capsys):
    code, _, err = run(["dsmc", "--alpha", "0.9", "--plot", "v.gif"], capsys)
    assert code == 2 and err.startswith("Error: plot: v.gif: give a .png, .pdf or .svg")


def test_dsmc_plot_refuses_a_users_image_before_running(capsys, tmp_path, monkeypatch):
    from granmix import dsmc as dsmc_module

    mine = tmp_path / "v.png"
    mine.write_bytes(b"my figure")
    monkeypatch.setattr(dsmc_module, "simulate", lambda *a, **k: pytest.fail("ran"))
    code, _, err = run(["dsmc", "--alpha", "0.9", "--plot", str(mine)], capsys)
    assert code == 2 and err.startswith("Error: plot: ") and "--force" in err
    assert err.count("\n") == 1 and mine.read_bytes() == b"my figure"


def test_velocity_figure_draws_every_species_and_the_gaussian():
    from granmix import Mixture, WhiteNoise
    from granmix.dsmc import simulate
    from granmix.figures import plot_velocity_distributions

    res = simulate(Mixture.create([1.0, 2.0, 4.0], restitution=0.8), WhiteNoise(),
                   particles=1500, collisions=10, burn_in=2)
    ax = plot_velocity_distributions(res).axes[0]
    lines = ax.get_lines()
    assert len(lines) == 4
    np.testing.assert_allclose(lines[-1].get_ydata(), res.distribution.gaussian)
    assert ax.get_yscale() == "log"


def test_numeric_hue_with_many_values_gets_a_colour_bar(tmp_path):
    from granmix.figures._sweep_plot import CONTINUOUS_HUE, plot_sweep
    from granmix.sweep import parse_spec, run_sweep

    n = CONTINUOUS_HUE + 3
    spec = parse_spec(f"""
        [axes]
        mass_ratio = {{log = [1, 10, 5]}}
        alpha = {{linear = [0.5, 0.95, {n}]}}
        """, source="hue.toml")
    ds = run_sweep(spec, tmp_path / "hue.nc", workers=1)
    fig = plot_sweep(ds, "mass_ratio", "alpha")
    assert len(fig.axes) == 2  # the plot and its colour bar
    main_ax = fig.axes[0]
    assert main_ax.get_legend() is None
    colours = {tuple(line.get_color()) for line in main_ax.get_lines()}
    assert len(colours) == n  # one colour per value, none repeated
    few = plot_sweep(ds.isel(alpha=slice(0, 3)), "mass_ratio", "alpha")
    assert len(few.axes) == 1 and len(few.axes[0].get_legend().get_texts()) == 3
