"""Helpers shared by the test modules (import as ``from helpers import ...``)."""

from __future__ import annotations

import numpy as np

#: The four body displacements [m].
DISPLACEMENTS = ("z_h", "z_b", "z_s", "z_u")


def max_error(a, b, names=DISPLACEMENTS) -> float:
    """max over ``names`` of max_t |a[name] - b[name]| (two Results or tables on one grid)."""
    return max(float(np.max(np.abs(np.asarray(a[n]) - np.asarray(b[n])))) for n in names)


def assert_cli_error(err: str, needle: str, out: str = "") -> str:
    """``err`` (a run's stderr) is one line ``qcfmu COMMAND: error: ...`` holding ``needle``.

    No traceback on stderr or ``out`` (stdout).  Returns the line.
    """
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("qcfmu ") and ": error: " in lines[0], err
    assert needle in lines[0], (needle, err)
    return lines[0]
