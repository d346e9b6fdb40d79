"""The process's private temporary folder: where FMUs are unpacked, removed at exit.

fmpy unpacks an FMU into a new folder of the temporary directory and never
removes it; libcosim unpacks into ``$TMPDIR/libcosim_<uuid>`` and removes it
only when its execution is destroyed (not when the process is interrupted or
ends first).  qcfmu therefore unpacks into one folder per process tree,
``$TMPDIR/qcfmu-XXXXXXXX`` (:func:`root`):

- :func:`extract` unpacks an FMU into a new subfolder; :func:`remove` deletes
  it when its instance is closed;
- :func:`redirect` runs a block (a libcosim or fmpy SSP run) with ``TMPDIR``
  and :data:`tempfile.tempdir` pointing into the folder, so what those
  libraries unpack lands there too;
- the process that made the folder removes it at exit (:mod:`atexit`: a
  normal end, an error, Ctrl-C); worker processes are handed their parent's
  folder (:func:`adopt`) and so leave nothing behind even when they are killed.

Only a process killed with SIGKILL leaves its folder behind.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import shutil
import tempfile
from pathlib import Path

_ROOT: Path | None = None


def _remove_tree(path: Path, owner: int) -> None:
    if os.getpid() == owner:  # never from a forked child
        shutil.rmtree(path, ignore_errors=True)


def root() -> Path:
    """This process's folder (made on first use, removed at exit by its maker)."""
    global _ROOT
    if _ROOT is None or not _ROOT.is_dir():
        _ROOT = Path(tempfile.mkdtemp(prefix="qcfmu-"))
        atexit.register(_remove_tree, _ROOT, os.getpid())
    return _ROOT


def adopt(path: str | os.PathLike | None) -> None:
    """Use ``path`` (a parent process's :func:`root`) if it exists on this machine."""
    global _ROOT
    if path and Path(path).is_dir():
        _ROOT = Path(path)


def extract(fmu: str | os.PathLike) -> str:
    """Unpack ``fmu`` into a new subfolder of :func:`root`; its path."""
    from fmpy import extract as fmpy_extract  # heavy: fmpy

    folder = tempfile.mkdtemp(prefix="fmu-", dir=root())
    try:
        return fmpy_extract(str(fmu), unzipdir=folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise


def remove(folder: str | os.PathLike | None) -> None:
    """Delete an unpacked FMU's folder (the loaded library stays mapped: Linux, macOS)."""
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def redirect():
    """Run the block with ``TMPDIR`` and ``tempfile.tempdir`` inside :func:`root`."""
    folder = tempfile.mkdtemp(prefix="tmp-", dir=root())
    old_env, old_tempdir = os.environ.get("TMPDIR"), tempfile.tempdir
    os.environ["TMPDIR"] = folder
    tempfile.tempdir = folder
    try:
        yield folder
    finally:
        tempfile.tempdir = old_tempdir
        if old_env is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old_env
