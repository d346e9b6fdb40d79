"""The package's metadata names its license (`pip show qcfmu` shows it)."""

from __future__ import annotations

import importlib.metadata
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_declares_the_license_and_ships_its_text():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"  # an SPDX expression (PEP 639)
    files = project["license-files"]
    assert files and all((ROOT / f).is_file() for f in files)
    assert "MIT License" in (ROOT / "LICENSE").read_text()


def test_installed_metadata_names_the_license():
    meta = importlib.metadata.metadata("qcfmu")
    assert meta.get("License-Expression") == "MIT"  # what `pip show` prints
