"""Every target a benchmark prints comes with its verdict: met / not met."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", BENCHMARKS, ids=[p.name for p in BENCHMARKS])
def test_each_printed_target_has_a_verdict(path):
    lines = path.read_text().splitlines()
    missing = []
    for i, line in enumerate(lines):
        if re.search(r"target\s*(<=|>=|<|>)", line) and ('f"' in line or "f'" in line):
            window = " ".join(lines[max(0, i - 3) : i + 4])
            if not re.search(r"verdict\(|\bmet\b", window):
                missing.append(f"{path.name}:{i + 1}: {line.strip()}")
    assert not missing, "targets printed without met / not met:\n" + "\n".join(missing)
