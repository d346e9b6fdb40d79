"""The process-pool executor survives a dead forkserver and stops cleanly when it cannot."""

from __future__ import annotations

import multiprocessing.forkserver
import os

import pytest

from qcfmu.studies import executor


def _square(x):
    return x * x


def _dead_forkserver(monkeypatch, failures):
    """Make the next ``failures`` worker starts fail as with a killed forkserver (None: all)."""
    real = multiprocessing.forkserver.connect_to_new_process
    calls = {"n": 0}

    def connect(fds):
        calls["n"] += 1
        if failures is None or calls["n"] <= failures:
            raise EOFError("unexpected EOF")  # what popen_forkserver reads from a dead one
        return real(fds)

    monkeypatch.setattr(multiprocessing.forkserver, "connect_to_new_process", connect)
    return calls


def test_a_dead_forkserver_is_replaced_and_every_task_runs(monkeypatch, capsys):
    calls = _dead_forkserver(monkeypatch, failures=1)
    got = dict(executor.execute(_square, list(range(6)), workers=2, start_method="forkserver"))
    assert got == {x: x * x for x in range(6)}
    assert calls["n"] >= 3  # the failed start, then a new pool's workers
    assert (
        "could not be started (EOFError: unexpected EOF); starting a new pool"
        in capsys.readouterr().err
    )


def test_a_forkserver_that_stays_dead_stops_the_run_with_a_clear_error(monkeypatch):
    calls = _dead_forkserver(monkeypatch, failures=None)
    with pytest.raises(
        executor.PoolFailed,
        match=r"could not be started 3 times in a row "
        r"\(EOFError: unexpected EOF\); 0 of 4",
    ):
        list(executor.execute(_square, list(range(4)), workers=2, start_method="forkserver"))
    assert calls["n"] == executor.MAX_POOL_RESTARTS + 1


def _die_once_then(arg):
    x, marker = arg
    if x == 0 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(7)
    return x * x


def test_finished_results_are_kept_when_the_replacement_pool_cannot_start(monkeypatch, tmp_path):
    """Worker dies (pool breaks); the forkserver is then dead for good: results so far stay."""
    real = multiprocessing.forkserver.connect_to_new_process
    marker = str(tmp_path / "died")

    def connect(fds):
        if os.path.exists(marker):  # after the first worker death: a dead forkserver
            raise BrokenPipeError(32, "Broken pipe")
        return real(fds)

    monkeypatch.setattr(multiprocessing.forkserver, "connect_to_new_process", connect)
    got = {}
    with pytest.raises(executor.PoolFailed, match="BrokenPipeError"):
        for task, result in executor.execute(
            _die_once_then,
            [(x, marker) for x in range(8)],
            workers=1 + 1,
            start_method="forkserver",
        ):
            got[task[0]] = result
    assert all(got[x] == x * x for x in got)
    assert 0 not in got
