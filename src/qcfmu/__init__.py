"""qcfmu: the 4-DOF driver-seat quarter-car ride-comfort model as FMI 2.0 co-simulation FMUs.

Layers, lowest first (README, Layout): core (the physics bundled into the FMUs) -> fmu (the
FMU glue) -> results -> cosim, reference, metrics, comfort -> validate, frequency, plots ->
studies -> cli.  The reference solvers are the independent witnesses the co-simulation is
validated against.  Importing this package is cheap: submodules load on demand.
"""

import re
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def __getattr__(name: str):
    """``qcfmu.__version__``: the installed distribution's version (pyproject.toml's)."""
    if name == "__version__":
        return _version()
    raise AttributeError(f"module 'qcfmu' has no attribute {name!r}")


def _version() -> str:
    try:
        return version("qcfmu")
    except PackageNotFoundError:  # a checkout used without installing it (build_fmu.py)
        pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
        found = re.search(r'^version = "([^"]+)"', pyproject.read_text(), re.M)
        if found is None:
            raise RuntimeError(f"no version in {pyproject}") from None
        return found.group(1)
