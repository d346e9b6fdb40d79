"""qcfmu: the 4-DOF driver-seat quarter-car ride-comfort model as FMI 2.0 co-simulation FMUs.

Data flows one way: parameters -> road / model -> FMUs (fmi/) -> master (cosim)
-> results -> metrics -> studies -> plots.  The reference solver (reference)
is the independent witness the co-simulation is validated against.
Importing this package is cheap: submodules load on demand.
"""

__version__ = "0.1.0"


def _release_pythonfmu_states_at_exit():
    """pythonfmu 0.7.0 binaries corrupt the heap at exit unless released first (qcfmu.fmu.teardown)."""
    from qcfmu.fmu.teardown import release_pythonfmu_states

    release_pythonfmu_states()


import atexit as _atexit  # noqa: E402

_atexit.register(_release_pythonfmu_states_at_exit)
del _atexit
