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

A process killed with SIGKILL cannot remove its folder, so the next qcfmu process
sweeps such folders away when it makes its own (:func:`sweep`): the maker of a
folder holds an exclusive lock on its ``.owner`` file for as long as it lives (the
system releases it when the process dies, however it dies), and a folder whose lock
can be taken belongs to nobody.  A folder without that file is not one of these
(its maker may be about to lock it, or it is another program's ``qcfmu-*`` folder,
such as the test suite's) and is left alone.
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import shutil
import tempfile
from pathlib import Path

PREFIX = "qcfmu-"
OWNER = ".owner"  #: the lock file of a folder's maker
_ROOT: Path | None = None
_OWNER_FD: int | None = None  # the open, locked owner file of this process's folder


def _remove_tree(path: Path, owner: int) -> None:
    if os.getpid() == owner:  # never from a forked child
        shutil.rmtree(path, ignore_errors=True)


def root() -> Path:
    """This process's folder (made on first use, removed at exit by its maker).

    Making it first sweeps away the folders of qcfmu processes that died without
    removing theirs (:func:`sweep`).
    """
    global _ROOT, _OWNER_FD
    if _ROOT is None or not _ROOT.is_dir():
        sweep()
        folder = Path(tempfile.mkdtemp(prefix=PREFIX))
        fd = os.open(folder / (OWNER + ".new"), os.O_WRONLY | os.O_CREAT, 0o600)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.replace(folder / (OWNER + ".new"), folder / OWNER)  # appears locked
        if _OWNER_FD is not None:
            os.close(_OWNER_FD)
        _ROOT, _OWNER_FD = folder, fd
        atexit.register(_remove_tree, _ROOT, os.getpid())
    return _ROOT


def sweep(directory: str | os.PathLike | None = None) -> list[Path]:
    """Remove the ``qcfmu-*`` folders of ``directory`` (default the temporary folder) whose
    maker is dead; return them.  A live maker holds the lock on its folder's owner file."""
    base = Path(directory or tempfile.gettempdir())
    removed = []
    for folder in sorted(base.glob(PREFIX + "*")):
        if not folder.is_dir() or folder.is_symlink() or folder == _ROOT or not _orphaned(folder):
            continue
        shutil.rmtree(folder, ignore_errors=True)
        removed.append(folder)
    return removed


def _orphaned(folder: Path) -> bool:
    try:
        fd = os.open(folder / OWNER, os.O_RDONLY)
    except OSError:
        return False  # no owner file (not a root() folder), or another user's
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False  # its maker lives
    finally:
        os.close(fd)
    return True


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
