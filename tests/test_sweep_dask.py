"""Sweeps on a Dask cluster: a real scheduler and two worker processes on 127.0.0.1.

The same spec and seed must give bit for bit the results of a local run.
"""

from __future__ import annotations

import json
import logging

import distributed
import pytest
import xarray as xr

from granmix.cli import main
from granmix.sweep import open_results, parse_spec, run_sweep

from test_sweep import SPEC, physics


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0", scheduler_port=0,
                                  silence_logs=logging.ERROR) as cl:
        cl.wait_for_workers(2, timeout=60)
        yield cl


def test_dask_equals_local_bit_for_bit(cluster, tmp_path):
    spec = parse_spec(SPEC, source="small.toml")
    local = run_sweep(spec, tmp_path / "local.nc", workers=1)
    remote = run_sweep(spec, tmp_path / "dask.nc", scheduler=cluster.scheduler_address)
    assert int(remote["dsmc_done"].sum()) == 4
    xr.testing.assert_identical(physics(remote), physics(local))
    # the cluster's workers ran the points, not this process
    prefixes = {str(p) for p in cluster.scheduler.task_prefixes}
    assert any(p.startswith("granmix") for p in prefixes), prefixes


def test_cli_scheduler_file(cluster, tmp_path, capsys):
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SPEC)
    sched = tmp_path / "scheduler.json"
    sched.write_text(json.dumps({"address": cluster.scheduler_address, "type": "Scheduler"}))
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec_path), "--out", str(tmp_path / "f.nc"), "--scheduler-file",
              str(sched), "--no-progress"])
    assert info.value.code == 0
    err = capsys.readouterr().err
    assert "DSMC on Dask cluster tcp://127.0.0.1:" in err and "(2 workers)" in err
    local = run_sweep(parse_spec(SPEC, source=str(spec_path)), tmp_path / "l.nc", workers=1)
    xr.testing.assert_identical(physics(open_results(tmp_path / "f.nc")), physics(local))


def test_unreachable_scheduler_is_a_parameter_error(tmp_path, capsys):
    spec_path = tmp_path / "small.toml"
    spec_path.write_text(SPEC)
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec_path), "--out", str(tmp_path / "u.nc"), "--scheduler",
              "tcp://127.0.0.1:9", "--connect-timeout", "2", "--no-progress", "-q"])
    assert info.value.code == 2
    assert capsys.readouterr().err.startswith("Error: scheduler: cannot reach")


def test_workers_with_another_granmix_version_are_refused(cluster, tmp_path, monkeypatch):
    import granmix

    monkeypatch.setattr(granmix, "__version__", "0.0.dev-other")
    spec = parse_spec(SPEC, source="small.toml")
    with pytest.raises(granmix.ParameterError, match="scheduler: 2 worker.*run granmix"):
        run_sweep(spec, tmp_path / "v.nc", scheduler=cluster.scheduler_address)
