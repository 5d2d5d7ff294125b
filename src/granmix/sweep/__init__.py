"""Parameter sweeps: a TOML spec, a grid, theory and DSMC at its points, resumable.

``load_spec(path)`` reads and checks a spec (:mod:`granmix.sweep.spec`);
``run_sweep(spec, out)`` solves the theory over the grid in vectorised calls,
runs DSMC at the chosen points on local processes or a Dask cluster, stores
each finished point at once (:mod:`granmix.sweep.store`) and writes an
xarray Dataset to netCDF (:mod:`granmix.sweep.assemble`).  See docs/sweep.md.
"""

from granmix.sweep.assemble import assemble, open_results, write_csv, write_netcdf
from granmix.sweep.grid import Grid, build_point, point_inputs
from granmix.sweep.runner import DEFAULT_ENGINE, evaluate_point, run_sweep
from granmix.sweep.spec import Axis, DSMCSettings, SpecError, SweepSpec, load_spec, parse_spec
from granmix.sweep.store import PointStore, StoreError, store_path

__all__ = ["load_spec", "parse_spec", "SweepSpec", "Axis", "DSMCSettings", "SpecError",
           "Grid", "build_point", "point_inputs", "run_sweep", "evaluate_point",
           "DEFAULT_ENGINE", "PointStore", "StoreError", "store_path", "assemble",
           "open_results", "write_netcdf", "write_csv"]
