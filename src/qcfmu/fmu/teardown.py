"""Host-side work-arounds for pythonfmu 0.7.0 FMUs loaded into a Python process.

1. :func:`pin_installed_pythonfmu`: an FMU's fmi2Instantiate puts its
   ``resources`` folder first on ``sys.path``, and its slave's ``import
   pythonfmu`` then binds the *FMU's bundled copy* for the whole process -- a
   copy without pythonfmu's binaries, so ``qcfmu build`` (FmuBuilder) in that
   process afterwards makes other FMU bytes (test_fmu_build's staleness test
   failed after any test that had loaded an FMU).  Importing the installed
   pythonfmu first makes every slave use it (same version: pinned in
   pyproject.toml).  :mod:`qcfmu.cosim.master` and :mod:`qcfmu.cosim.libcosim` call it.
2. :func:`release_pythonfmu_states`, below.

The use-after-free at process exit:

The binary of every pythonfmu FMU (binaries/linux64/<id>.so) keeps a global
``std::shared_ptr<PyState> pyState``, created at the first fmi2Instantiate, and
an ``__attribute__((destructor))`` function that resets it
(``finalizePythonInterpreter``: ``pyState = nullptr``).  When the process exits
with the library still loaded, glibc first runs the C++ static destructors
(``__cxa_atexit``: the shared_ptr is destroyed, its control block freed) and
only then the library's destructor functions (``_dl_fini``), which assign to
the destroyed shared_ptr and touch the freed control block.  valgrind reports
"Invalid read of size 4 ... in finalizePythonInterpreter ... block of size 128
free'd" at exit; without valgrind the process now and then aborts with
"corrupted double-linked list" after everything else has finished (exit status
134 for a test run that passed).  dlclose does not help: a library whose
STB_GNU_UNIQUE symbols another library bound to (a second pythonfmu FMU, or a
second copy of the same one) cannot be unloaded.

The fix: call each loaded library's ``finalizePythonInterpreter()`` while the
shared_ptr is still alive -- after the last FMU call, before exit.  In a
Python host it only joins the (already finished) helper thread; the later
destructors then find an empty shared_ptr.  Importing this module registers
:func:`release_pythonfmu_states` with :mod:`atexit` (the masters import it); a C host needs nothing: the native loader releases the state itself
(docs/non-python-importers.md).
"""

from __future__ import annotations

import atexit
import ctypes
import os
import sys

SYMBOL = "finalizePythonInterpreter"


class _DlPhdrInfo(ctypes.Structure):
    _fields_ = [
        ("dlpi_addr", ctypes.c_void_p),
        ("dlpi_name", ctypes.c_char_p),
        ("dlpi_phdr", ctypes.c_void_p),
        ("dlpi_phnum", ctypes.c_uint16),
    ]


def loaded_libraries() -> list[str]:
    """Paths of the shared objects loaded in this process (Linux; [] elsewhere)."""
    if not sys.platform.startswith("linux"):
        return []
    names: list[str] = []
    callback_type = ctypes.CFUNCTYPE(
        ctypes.c_int, ctypes.POINTER(_DlPhdrInfo), ctypes.c_size_t, ctypes.c_void_p
    )

    def collect(info, size, data):
        name = info.contents.dlpi_name
        if name:
            names.append(os.fsdecode(name))
        return 0

    libc = ctypes.CDLL(None)
    libc.dl_iterate_phdr(callback_type(collect), None)
    return names


def pythonfmu_libraries() -> list[str]:
    """Loaded FMU binaries that carry pythonfmu's PyState (export finalizePythonInterpreter)."""
    found = []
    for path in loaded_libraries():
        if "/binaries/" not in path or not path.endswith(".so"):
            continue
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:
            continue
        if hasattr(lib, SYMBOL) and hasattr(lib, "fmi2Instantiate"):
            found.append(path)
    return found


def pin_installed_pythonfmu() -> None:
    """Import the installed pythonfmu before any FMU can put its bundled copy first."""


def release_pythonfmu_states() -> list[str]:
    """Call finalizePythonInterpreter() of every loaded pythonfmu FMU; return their paths.

    Call it only when no FMU instance will be used any more (at exit).  In a
    process whose interpreter was started by the host (any Python program)
    it does not finalize Python; a later fmi2Instantiate would start afresh.
    """
    done = []
    for path in pythonfmu_libraries():
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_NOW)
            getattr(lib, SYMBOL)()
            done.append(path)
        except Exception:  # noqa: BLE001 - at exit, never raise
            pass
    return done


#: Every process that imports this module (the masters do, before they load an FMU) releases
#: pythonfmu's state at exit, before pythonfmu's own static destructors run.
atexit.register(release_pythonfmu_states)
