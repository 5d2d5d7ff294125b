"""`granmix ratio --table` through Arrow's CSV reader and writer: every column round trips,
N species, spaces and quotes around numbers, blank lines, the line numbers of malformed
rows counted in the file, and tables longer than one block of the reader, solver and writer."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from granmix import Mixture, WhiteNoise
from granmix.cli import main
from granmix.cli import _ratio_table as ratio_table
from granmix.theory import steady_state


def cli(capsys, *args):
    with pytest.raises(SystemExit) as info:
        main(list(args))
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


def solved(capsys, tmp_path, text, *options):
    """The results table of ``granmix ratio --table`` of the CSV ``text``."""
    src = tmp_path / "t.csv"
    src.write_text(text)
    out = tmp_path / "o.csv"
    code, _, err = cli(capsys, "ratio", "--table", str(src), "--out", str(out), *options)
    assert code == 0, err
    return pd.read_csv(out)


def test_every_column_round_trips_for_three_species(capsys, tmp_path):
    got = solved(capsys, tmp_path, "mass1,mass2,mass3,diameter2,alpha12,alpha13\n"
                 "1,2,4,1.5,0.7,0.8\n\n 1 ,\"3\",0.5,,0.6,0.9\n", "--alpha", "0.9")
    names = [c for c, _ in ratio_table.result_columns(3)]
    assert list(got.columns) == ["mass1", "mass2", "mass3", "diameter2", "alpha12", "alpha13", *names,
                                 "success", "message"]
    for k, (m, sigma2, a12, a13) in enumerate([((1, 2, 4), 1.5, 0.7, 0.8),
                                               ((1, 3, 0.5), 1.0, 0.6, 0.9)]):
        mix = Mixture.create(list(m), [1.0, sigma2, 1.0],
                             restitution={"*": 0.9, "12": a12, "13": a13})
        ref = steady_state(mix, WhiteNoise())
        np.testing.assert_allclose([got[f"T{i}"][k] for i in (1, 2, 3)], ref.temperatures,
                                   rtol=1e-10)
        np.testing.assert_allclose([got[f"zeta{i}"][k] for i in (1, 2, 3)],
                                   ref.cooling_rates, rtol=1e-10)
        assert got["ratio23"][k] == pytest.approx(ref.temperatures[1] / ref.temperatures[2],
                                                  rel=1e-12)
        assert got["success"][k] and got["message"][k] == "steady state found"
    assert np.isnan(got["diameter2"][1])  # an empty cell is written back empty
    # in the file's text too (it read "nan", as if NaN had been given); a result that
    # was not found stays "nan"
    row = (tmp_path / "o.csv").read_text().splitlines()[2].split(",")
    assert row[:4] == ["1", "3", "0.5", ""]


@pytest.mark.parametrize("data,line,words", [
    (b"mass2,alpha12\n2,0.8\n\n\n3,1.5\n", 5, "alpha"),          # blank lines counted
    (b"mass2,alpha12\n2,0.8\n\n3\n", 4, "fewer cells"),
    (b"mass2,alpha12\n2,0.8\n3,0.8,1\n", 3, "more cells"),
    (b"mass2,alpha12\n2, 0.8 \n3,abc\n", 3, "'abc' is not a number"),  # the text route
    (b"\xef\xbb\xbfmass2,alpha12\n2,0.8\n-3,0.8\n", 3, "mass"),
])
def test_malformed_rows_are_refused_with_their_line(capsys, tmp_path, data, line, words):
    src = tmp_path / "t.csv"
    src.write_bytes(data)
    code, _, err = cli(capsys, "ratio", "--table", str(src), "--alpha", "0.9")
    assert code == 2
    assert f"line {line}" in err and words in err and len(err.strip().splitlines()) == 1


def test_long_table_in_blocks_matches_one_call(capsys, tmp_path, monkeypatch):
    # small blocks: the reader's, the solver's and the writer's boundaries all fall inside
    monkeypatch.setattr(ratio_table, "CHUNK_ROWS", 64)
    monkeypatch.setattr(ratio_table, "WRITE_ROWS", 50)
    rng = np.random.default_rng(3)
    n = 700
    m2 = 10 ** rng.uniform(-2, 2, n)
    a12 = rng.uniform(0.3, 1.0, n)
    a12[::97] = 1.0  # elastic rows: no steady state, written with the reason
    src = tmp_path / "t.csv"
    pd.DataFrame({"mass2": m2, "alpha11": 0.9, "alpha22": 0.9, "alpha12": a12}).to_csv(
        src, index=False)
    out = tmp_path / "o.csv"
    code, _, _ = cli(capsys, "ratio", "--table", str(src), "--out", str(out), "--alpha", "0.9")
    got = pd.read_csv(out)
    alpha = np.full((n, 2, 2), 0.9)
    alpha[:, 0, 1] = alpha[:, 1, 0] = a12
    ref = steady_state(Mixture.binary(m2, 1.0, 1.0, alpha), WhiteNoise())
    assert code == (0 if ref.success.all() else 1)
    np.testing.assert_array_equal(got["success"].to_numpy(), ref.success)
    np.testing.assert_array_equal(got["message"].to_numpy(), ref.message)
    np.testing.assert_array_equal(got["mass2"].to_numpy(), m2)  # shortest round trip: exact
    np.testing.assert_allclose(got["temperature_ratio"], ref.temperature_ratio, rtol=1e-15)


def _binary_table(path, n, seed=5):
    rng = np.random.default_rng(seed)
    pd.DataFrame({"mass2": 10 ** rng.uniform(-2, 2, n), "alpha11": rng.uniform(0.3, 1, n),
                  "alpha22": 0.9, "alpha12": rng.uniform(0.3, 1, n)}).to_csv(path, index=False)


def test_data_goes_to_the_disk_while_it_is_written(capsys, tmp_path, monkeypatch):
    # the written part handed to the disk every SYNC_BYTES (here every few blocks), in a
    # thread; the bytes are those of a table written without it
    import os
    import time

    src = tmp_path / "t.csv"
    _binary_table(src, 600)
    monkeypatch.setattr(ratio_table, "CHUNK_ROWS", 64)
    monkeypatch.setattr(ratio_table, "WRITE_ROWS", 50)
    monkeypatch.setattr(ratio_table, "SYNC_BYTES", 1 << 60)  # never before the end
    code, _, err = cli(capsys, "ratio", "--table", str(src), "--out", str(tmp_path / "a.csv"))
    assert code == 0, err
    calls = []
    real = os.fdatasync

    def fdatasync(fd):
        calls.append(fd)
        real(fd)

    monkeypatch.setattr(os, "fdatasync", fdatasync)
    monkeypatch.setattr(ratio_table, "SYNC_BYTES", 20_000)
    # the writer waits for each hand-over it requests, so that none coalesces with the
    # next (the thread may run late on a loaded machine: one sync for several requests,
    # or none before the end, is allowed in a run but would make the count vary here)
    wrote = ratio_table._Syncer.wrote

    def wrote_and_wait(self, size):
        n0, before = len(calls), self._pending
        wrote(self, size)
        if self._pending < before + size:  # a hand-over was requested
            deadline = time.monotonic() + 30
            while len(calls) == n0 and time.monotonic() < deadline:
                time.sleep(0.001)

    monkeypatch.setattr(ratio_table._Syncer, "wrote", wrote_and_wait)
    code, _, err = cli(capsys, "ratio", "--table", str(src), "--out", str(tmp_path / "b.csv"))
    assert code == 0, err
    size = (tmp_path / "b.csv").stat().st_size
    assert 2 <= len(calls) <= size // 20_000
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_a_disk_error_while_writing_is_one_line_and_leaves_no_file(capsys, tmp_path,
                                                                   monkeypatch):
    import errno
    import os
    import threading

    src = tmp_path / "t.csv"
    _binary_table(src, 300)
    monkeypatch.setattr(ratio_table, "WRITE_ROWS", 20)
    monkeypatch.setattr(ratio_table, "SYNC_BYTES", 2_000)

    def fdatasync(fd):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(os, "fdatasync", fdatasync)
    out = tmp_path / "o.csv"
    code, _, err = cli(capsys, "ratio", "--table", str(src), "--out", str(out))
    assert code == 2
    assert "cannot write" in err and os.strerror(errno.EIO) in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == [src]  # neither the table nor a temporary file
    assert not [t for t in threading.enumerate() if t.name.startswith("granmix-")]


def test_a_sync_asked_for_just_before_the_close_still_reports_its_error(tmp_path,
                                                                         monkeypatch):
    """The writer closes right after asking for a sync, before the sync thread has
    woken (what a loaded machine made happen in the test above): the sync is still
    made and its error raised (it was lost: the thread saw the close and returned)."""
    import errno
    import os

    def fdatasync(fd):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(os, "fdatasync", fdatasync)
    with open(tmp_path / "f", "wb") as sink:
        for _ in range(20):
            with pytest.raises(OSError, match=os.strerror(errno.EIO)):
                with ratio_table._Syncer(sink) as syncer:
                    syncer.wrote(ratio_table.SYNC_BYTES)


@pytest.mark.parametrize("data,code", [
    (b"mass2,alpha12\n2,0.8\n3,0.7\n", 0),
    (b"mass2,alpha12\n2,0.8\n3,abc\n", 2),   # refused while the solver loads
    (b"mass1,mass2,mass3\n1,2,3\n", 0),      # three species: nothing is loaded ahead
])
def test_the_solver_loading_thread_has_ended_when_the_command_returns(capsys, tmp_path, data,
                                                                      code):
    import threading

    src = tmp_path / "t.csv"
    src.write_bytes(data)
    got, _, err = cli(capsys, "ratio", "--table", str(src), "--alpha", "0.9")
    assert got == code, err
    assert not [t for t in threading.enumerate() if t.name.startswith("granmix-")]


def test_text_columns_are_coded_as_their_distinct_texts():
    # whole-column comparisons for the first few distinct values, cell by cell past them
    # or at a NaN (not equal to itself); None and NaN are empty texts
    nan = float("nan")
    for column in ([], [None, None], ["a", "b", None, "a", nan, "c", 1.5, "a", nan],
                   [str(k % 40) for k in range(300)] + [None, "7"]):
        column = np.array(column, dtype=object)
        codes, texts = ratio_table._codes(column)
        assert [texts[c] for c in codes] == [ratio_table._cell(v) for v in column]
        assert len(texts) <= len(column)


def test_the_solver_runs_on_the_workqueue_threads_set_by_the_loading_thread(tmp_path):
    # a fresh process: the layer is chosen once, at the first parallel launch (here the
    # loading thread's one-point solve), unless NUMBA_THREADING_LAYER says otherwise
    import os
    import subprocess
    import sys

    src = tmp_path / "t.csv"
    src.write_text("mass2,alpha12\n2,0.8\n")
    code = ("import sys, numba\nfrom granmix.cli import main\n"
            f"try:\n    main(['ratio', '--table', {str(src)!r}, '--alpha', '0.9'])\n"
            "except SystemExit as exc:\n    assert exc.code == 0, exc.code\n"
            "print(numba.threading_layer(), file=sys.stderr)\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines()[-1] == "workqueue"


def test_an_alpha_column_sets_every_pair_and_alpha_ij_columns_override_it(capsys, tmp_path):
    # as --alpha 0.9 12=0.8; the column was refused as unknown
    got = solved(capsys, tmp_path, "mass1,mass2,alpha12,alpha\n1,2,0.8,0.9\n1,2,,0.7\n1,3,0.6,\n",
                 "--alpha", "0.5")
    for k, (m2, alpha) in enumerate([(2, {"*": 0.9, "12": 0.8}), (2, 0.7),
                                     (3, {"*": 0.5, "12": 0.6})]):
        ref = steady_state(Mixture.create([1.0, m2], restitution=alpha), WhiteNoise())
        assert got["temperature_ratio"][k] == pytest.approx(ref.temperature_ratio, rel=1e-12)
    src = tmp_path / "t.csv"
    src.write_text("mass2,alpha\n2,0.9\n2,\n")
    code, _, err = cli(capsys, "ratio", "--table", str(src))
    assert code == 2 and "line 3: an empty cell in column alpha" in err


def test_a_fractional_dimension_is_named_as_a_number(capsys, tmp_path):
    src = tmp_path / "t.csv"
    src.write_text("mass2,alpha,dim\n2,0.9,2.5\n")
    code, _, err = cli(capsys, "ratio", "--table", str(src))
    assert code == 2 and "line 2: dim: 2.5 is not an integer" in err, err
