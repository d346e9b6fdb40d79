"""qcfmu: the 4-DOF driver-seat quarter-car ride-comfort model as FMI 2.0 co-simulation FMUs.

Data flows one way: parameters -> road / model -> FMUs (fmi/) -> master (cosim)
-> results -> metrics -> studies -> plots.  The reference solver (reference)
is the independent witness the co-simulation is validated against.
Importing this package is cheap: submodules load on demand.
"""

import atexit
import re
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from qcfmu.fmu.teardown import release_pythonfmu_states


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


def _release_pythonfmu_states_at_exit():
    """pythonfmu 0.7.0 binaries corrupt the heap at exit unless released first (qcfmu.fmu.teardown)."""
    release_pythonfmu_states()


atexit.register(_release_pythonfmu_states_at_exit)
