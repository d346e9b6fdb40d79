"""Result files get the mode the umask gives (not mkstemp's 0600)."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

from qcfmu.fmu import build
from qcfmu.results import write_atomic, write_csv_atomic
from qcfmu.studies.store import RowStore


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def test_written_files_get_the_mode_the_umask_gives(umask, tmp_path):
    want = 0o666 & ~umask  # 0644 for 022, as `open` gives
    paths = [
        write_atomic(tmp_path / "a.txt", "x\n"),
        write_atomic(tmp_path / "b.bin", b"x"),
        write_csv_atomic(tmp_path / "c.csv", {"time": np.arange(3.0)}),
    ]
    store = RowStore(tmp_path, "t", ["length", "speed_kmh", "K_s", "C_s", "x"], {"a": 1})
    store.append({"length": 1.0, "speed_kmh": 10.0, "K_s": 2.0, "C_s": 3.0, "x": 0.5})
    store.add_failure({"length": 1.0, "error": "e"})
    store.finalize()
    paths += [store.path, store.settings_path, store.failures_path]
    build._write_zip(tmp_path / "d.fmu", {"modelDescription.xml": b"<x/>"})
    paths.append(tmp_path / "d.fmu")
    assert {p.name: oct(_mode(p)) for p in paths} == {p.name: oct(want) for p in paths}
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # no temporary left


def test_umask_022_gives_0644(tmp_path):
    old = os.umask(0o022)
    try:
        assert _mode(write_atomic(tmp_path / "speed.csv", "x\n")) == 0o644
    finally:
        os.umask(old)
