"""Progress: a bar on a terminal for long runs and studies, nothing in logs and pipes."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios
import threading

import pytest

from qcfmu import reference
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import master

LONG_RUN = ["simulate", "--road", "iso8608", "--length", "100", "--speed-kmh", "36"]


def _on_terminal(args, cwd):
    """Run ``python -m qcfmu args`` with stderr on a pseudo-terminal (100 columns)."""
    m, s = pty.openpty()
    fcntl.ioctl(s, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    chunks = []

    def read():
        while True:
            try:
                data = os.read(m, 65536)
            except OSError:  # EIO: the terminal's other end is closed
                return
            if not data:
                return
            chunks.append(data)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        p = subprocess.run(
            [sys.executable, "-m", "qcfmu", *args],
            cwd=cwd,
            stderr=s,
            stdout=subprocess.PIPE,
            text=True,
            timeout=600,
        )
    finally:
        os.close(s)
    reader.join(10)
    os.close(m)
    return p, b"".join(chunks).decode("utf-8", "replace")


def _piped(args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "qcfmu", *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


@pytest.mark.subprocess
@pytest.mark.parametrize(
    "args, bar",
    [
        (LONG_RUN, "simulate:"),
        (["reference", *LONG_RUN[1:]], "reference:"),
        (["study", "speed", "--lengths", "1", "--speeds", "10,20", "--workers", "1"], "speed:"),
    ],
    ids=["simulate", "reference", "study"],
)
def test_a_bar_on_a_terminal_and_nothing_in_a_pipe(args, bar, tmp_path):
    out = ["--out", "study"] if args[0] == "study" else ["--out", "x.csv"]
    p, err = _on_terminal([*args, *out], tmp_path)
    assert p.returncode == 0, err
    assert bar in err and "%|" in err, err
    p = _piped([*args, *out], tmp_path)
    assert p.returncode == 0, p.stderr
    assert "%|" not in p.stderr and bar not in p.stderr, p.stderr


def test_solve_and_run_report_progress_up_to_the_total():
    road = RoadSpec.from_kmh(36, profile="iso8608", length=30.0)
    calls = []
    reference.solve(
        road,
        reference.output_times(road.default_stop_time, 1e-3),
        progress=lambda done, total: calls.append((done, total)),
    )
    assert calls and calls[-1][0] == calls[-1][1]
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))
    steps = []
    master.simulate(road, progress=lambda done, total: steps.append((done, total)))
    assert len(steps) > 2 and steps[-1][0] == steps[-1][1] == round(road.default_stop_time / 1e-3)
