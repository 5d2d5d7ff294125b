"""``granmix ratio``: steady species temperatures and gamma = T1/T2 from the theory."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import click
import numpy as np

from granmix.atomic import atomic_write_text
from granmix.cli.options import (CHI_CHOICES, HEATING_CHOICES, dump_json, heating_from_options,
                                 mixture_from_options, species_options)
from granmix.mixture import Mixture, ParameterError
from granmix.theory import CLOSURES, steady_state

#: columns of a ``--table`` file; every one is optional
TABLE_COLUMNS = ("dim", "m1", "m2", "sigma1", "sigma2", "n1", "n2", "alpha11", "alpha22",
                 "alpha12", "heating", "chi", "packing")
RESULT_COLUMNS = ("temperature_ratio", "T1", "T2", "success")


@click.command()
@species_options
@click.option("--table", "table", type=click.Path(dir_okay=False), default=None,
              help="CSV of parameter points, one per row (columns: " + ",".join(TABLE_COLUMNS)
                   + "); missing columns take this command's other options.")
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="With --table: write the results here (default: standard output).")
@click.option("--json", "as_json", is_flag=True, help="JSON output (JSON lines with --table).")
@click.option("--closure", "closure", type=click.Choice(list(CLOSURES)), default="gaussian",
              show_default=True,
              help="Moment closure: the paper's Gaussian theory or the first Sonine "
                   "approximation (prints each species' kurtosis a2).")
def ratio(dim, mass, diameter, density, alpha, chi, packing, heating, noise, temperature, bath,
          tracer, table, out, as_json, closure):
    """Steady temperatures of each species and their ratio gamma = T1/T2.

    Solves the Gaussian energy balance eq:T1T2 of Barrat and Trizac (2002)
    for the chosen heating.  Example:

      granmix ratio --dim 3 --mass 1 3.6 --alpha 0.85 --heating white-noise --json
    """
    if table is not None:
        defaults = dict(dim=dim, mass=mass, diameter=diameter, density=density, alpha=alpha,
                        chi=chi, packing=packing, heating=heating, noise=noise,
                        temperature=temperature, bath=bath, tracer=tracer, closure=closure)
        _run_table(table, out, as_json, defaults)
        return
    if out is not None:
        raise ParameterError("out: --out goes with --table")
    mixture = mixture_from_options(dim, mass, diameter, density, alpha, chi, packing)
    heat = heating_from_options(heating, noise, temperature, bath, tracer, mixture.n_species)
    result = steady_state(mixture, heat, closure=closure)
    if as_json:
        payload = result.to_dict()
        payload["inputs"] = {"heating": heating, "noise": noise, "temperature": temperature,
                             **mixture.to_dict()}
        if heating == "elastic-bath":
            payload["inputs"]["bath"] = bath
        if heating == "tracer":
            payload["inputs"]["tracer"] = tracer
        click.echo(dump_json(payload))
    else:
        click.echo(_readable(mixture, heating, heat, result))
    if not result.success:
        sys.exit(1)


def _readable(mixture, heating_name, heating, result) -> str:
    lines = [f"granmix ratio: d = {mixture.dim}, heating {heating_name}, "
             f"chi {mixture.correlation if isinstance(mixture.correlation, str) else 'explicit'}, "
             f"packing fraction {float(mixture.packing):.6g}"]
    sonine = result.closure != "gaussian"
    if sonine:
        lines[0] += f", closure {result.closure}"
    lines.append(f"{'species':>7} {'mass':>10} {'diameter':>10} {'density':>10} "
                 f"{'T_i':>14} {'zeta_i':>14}" + (f" {'a2_i':>12}" if sonine else ""))
    for i in range(mixture.n_species):
        lines.append(f"{i + 1:>7} {mixture.mass[i]:>10.5g} {mixture.diameter[i]:>10.5g} "
                     f"{mixture.density[i]:>10.5g} {result.temperatures[i]:>14.8g} "
                     f"{result.cooling_rates[i]:>14.8g}"
                     + (f" {result.a2[i]:>12.6g}" if sonine else ""))
    lines.append(f"temperature ratio T1/T2 = {result.temperature_ratio:.10g}")
    if heating_name == "free-cooling":
        lines.append(f"common cooling rate zeta = {float(result.cooling_rate):.10g} "
                     f"at mixture temperature {heating.temperature:g}")
    if not result.success:
        lines.append(f"warning: {result.message}")
    return "\n".join(lines)


# --------------------------------------------------------------- --table
def _read_table(path: str):
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ParameterError(f"table: cannot read {path!r}: {exc.strerror}") from None
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None:
        raise ParameterError(f"table: {path!r} is empty (a header row is needed)")
    header = [h.strip() for h in reader.fieldnames]
    unknown = [h for h in header if h not in TABLE_COLUMNS]
    if unknown:
        raise ParameterError(f"table: unknown column {unknown[0]!r}; allowed: "
                             + ",".join(TABLE_COLUMNS))
    rows = []
    for raw in reader:
        rows.append({k.strip(): (v.strip() if isinstance(v, str) else v)
                     for k, v in raw.items() if k is not None})
    return header, rows


def _column(rows, name, default, convert, path):
    values = []
    for number, row in enumerate(rows, start=2):
        text = row.get(name)
        if text is None or text == "":
            values.append(default)
            continue
        try:
            values.append(convert(text))
        except ValueError:
            raise ParameterError(f"table: {path} line {number}: {name}: {text!r} is not "
                                 f"a valid value") from None
    return values


def _run_table(path, out, as_json, defaults):
    header, rows = _read_table(path)
    base = mixture_from_options(defaults["dim"], defaults["mass"], defaults["diameter"],
                                defaults["density"], defaults["alpha"], "boltzmann", None)
    if base.n_species != 2:
        raise ParameterError("mass: --table works with two species")
    alpha0 = base.restitution
    cols = {
        "dim": _column(rows, "dim", defaults["dim"], int, path),
        "m1": _column(rows, "m1", base.mass[0], float, path),
        "m2": _column(rows, "m2", base.mass[1], float, path),
        "sigma1": _column(rows, "sigma1", base.diameter[0], float, path),
        "sigma2": _column(rows, "sigma2", base.diameter[1], float, path),
        "n1": _column(rows, "n1", base.density[0], float, path),
        "n2": _column(rows, "n2", base.density[1], float, path),
        "alpha11": _column(rows, "alpha11", alpha0[0, 0], float, path),
        "alpha22": _column(rows, "alpha22", alpha0[1, 1], float, path),
        "alpha12": _column(rows, "alpha12", alpha0[0, 1], float, path),
        "heating": _column(rows, "heating", defaults["heating"], str, path),
        "chi": _column(rows, "chi", defaults["chi"], str, path),
        "packing": _column(rows, "packing", defaults["packing"], float, path),
    }
    for number, (h, c) in enumerate(zip(cols["heating"], cols["chi"]), start=2):
        if h not in HEATING_CHOICES:
            raise ParameterError(f"table: {path} line {number}: heating: unknown mechanism "
                                 f"{h!r}; choose one of {', '.join(HEATING_CHOICES)}")
        if c not in CHI_CHOICES:
            raise ParameterError(f"table: {path} line {number}: chi: unknown model {c!r}; "
                                 f"choose one of {', '.join(CHI_CHOICES)}")
    n_rows = len(rows)
    ratio = np.full(n_rows, np.nan)
    temps = np.full((n_rows, 2), np.nan)
    success = np.zeros(n_rows, dtype=bool)
    groups: dict[tuple, list[int]] = {}
    for k in range(n_rows):
        key = (cols["dim"][k], cols["heating"][k], cols["chi"][k], cols["packing"][k] is None)
        groups.setdefault(key, []).append(k)
    for (dim, heating, chi, no_packing), index in groups.items():
        idx = np.array(index)
        arr = {name: np.array([cols[name][k] for k in index], dtype=float)
               for name in ("m1", "m2", "sigma1", "sigma2", "n1", "n2", "alpha11", "alpha22",
                            "alpha12")}
        packing = None if no_packing else np.array([cols["packing"][k] for k in index])
        try:
            mixture = _batch_mixture(arr, dim, chi, packing)
            heat = heating_from_options(heating, defaults["noise"], defaults["temperature"],
                                        defaults["bath"], defaults["tracer"], 2)
        except ParameterError as exc:
            raise ParameterError(_locate_error(exc, arr, dim, chi, packing, idx, path)) from None
        result = steady_state(mixture, heat, closure=defaults.get("closure", "gaussian"))
        ratio[idx] = result.temperature_ratio
        temps[idx] = result.temperatures
        success[idx] = result.success
    _write_table(header, rows, ratio, temps, success, out, as_json)


def _batch_mixture(arr, dim, chi, packing):
    mass = np.stack([arr["m1"], arr["m2"]], axis=-1)
    diameter = np.stack([arr["sigma1"], arr["sigma2"]], axis=-1)
    density = np.stack([arr["n1"], arr["n2"]], axis=-1)
    alpha = np.empty(mass.shape[:-1] + (2, 2))
    alpha[..., 0, 0] = arr["alpha11"]
    alpha[..., 1, 1] = arr["alpha22"]
    alpha[..., 0, 1] = alpha[..., 1, 0] = arr["alpha12"]
    return Mixture.create(mass, diameter, density, alpha, dim=dim, correlation=chi,
                          packing=packing)


def _locate_error(exc, arr, dim, chi, packing, idx, path) -> str:
    """Find the first row of a failing group, to name its line in the message."""
    for j, k in enumerate(idx):
        one = {name: v[j:j + 1] for name, v in arr.items()}
        try:
            _batch_mixture(one, dim, chi, None if packing is None else packing[j:j + 1])
        except ParameterError as row_exc:
            return f"table: {path} line {k + 2}: {row_exc}"
    return f"table: {path}: {exc}"


def _write_table(header, rows, ratio, temps, success, out, as_json):
    buf = io.StringIO()
    if as_json:
        for k, row in enumerate(rows):
            record = {h: row.get(h, "") for h in header}
            record.update(temperature_ratio=_num(ratio[k]), T1=_num(temps[k, 0]),
                          T2=_num(temps[k, 1]), success=bool(success[k]))
            buf.write(json.dumps(record) + "\n")
    else:
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow(list(header) + list(RESULT_COLUMNS))
        for k, row in enumerate(rows):
            writer.writerow([row.get(h, "") for h in header]
                            + [repr(float(ratio[k])), repr(float(temps[k, 0])),
                               repr(float(temps[k, 1])), str(bool(success[k])).lower()])
    if out is None:
        click.echo(buf.getvalue(), nl=False)
    else:
        atomic_write_text(out, buf.getvalue())


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


__all__ = ["ratio"]
