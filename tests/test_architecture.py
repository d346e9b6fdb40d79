"""The package's shape: the import contracts of pyproject.toml ([tool.importlinter]) hold.

The contracts: one-way layers (core < fmu < results < masters and analysis < validate and plots
< studies < cli), the reference never imports the FMUs' equations or glue, and no import cycles
between the modules of any package.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent)) or shutil.which(name)
    assert path, f"{name} is not installed (it is in the test extra of pyproject.toml)"
    return path


@pytest.mark.subprocess
def test_import_contracts_are_kept():
    r = subprocess.run([_tool("lint-imports"), "--no-cache"], cwd=ROOT, capture_output=True,
                       text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert "0 broken" in r.stdout
