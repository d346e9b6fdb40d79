"""Simulation results: one container for the co-simulation and the reference.

A :class:`Result` holds a time vector [s] and one array per signal, in the
column order of :data:`COLUMNS` (the CSV layout of ``qcfmu reference`` and
``qcfmu simulate``).  Signs and units:

- ``z_h z_b z_s z_u`` [m]: displacements from static equilibrium, positive up.
- ``v_*`` [m/s], ``a_*`` [m/s2]: their time derivatives.
- ``z_y v_y a_y``: road height under the tire and its derivatives.
- ``tire_deflection`` [m] = z_y - z_u: dynamic tire compression (positive = more
  compressed than at rest).
- ``tire_force`` [N] = K_t (delta_static + z_y - z_u): the road's push on the
  wheel, static load included; negative means the wheel has left the road (the
  linear model lets the tire pull).
- ``suspension_travel`` [m] = z_s - z_u: positive = suspension extended.
- ``contact`` [1 or 0]: whether the tire pushes on the road.  With the linear
  tire it is 0 where the tire pulls (tire_force < 0); with the unilateral tire,
  0 while the wheel is in the air (tire_force is 0 there).
- ``touchdown_velocity`` [m/s]: with the unilateral tire, the speed v_y - v_u
  at which the wheel last met the road again (positive = landing; 0 before the
  first landing); always 0 with the linear tire.
- ``seat_force`` [N]: the seat cushion's total push on the occupant (lower body),
  static load included, (M_h+M_b) g + K_c (z_s - z_b) + C_c (v_s - v_b) for the
  linear cushion (negative means it pulls the occupant down); the unilateral
  cushion's is never below 0 (docs/hardware.md).
- ``seat_contact`` [1 or 0] (the car FMU's output ``seat_in_contact``): whether the
  cushion pushes on the occupant.  With the linear cushion 0 where it pulls
  (seat_force < 0); with the unilateral cushion 0 while the occupant is off it
  (seat_force is 0 there).
- ``stop_force`` [N]: the suspension stops' force on the sprung mass, positive
  up: positive while the compression (bump) stop pushes the bodies apart,
  negative while the rebound stop pulls them together, 0 off the stops (and
  always with ``bump_stops = off``).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import itertools
import json
import math
import numbers
import os
import secrets
import sys
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qcfmu.core.parameters import unknown_name_message

COLUMNS: tuple[str, ...] = (
    *(f"{q}_{body}" for q in "zva" for body in "hbsu"),  # z_h z_b z_s z_u v_h ... a_u
    "z_y",
    "v_y",
    "a_y",
    "tire_deflection",
    "tire_force",
    "suspension_travel",
    "contact",
    "touchdown_velocity",
    "seat_force",
    "seat_contact",
    "stop_force",
)

UNITS: dict[str, str] = {
    **{c: "m" for c in ("z_h", "z_b", "z_s", "z_u", "z_y", "tire_deflection", "suspension_travel")},
    **{c: "m/s" for c in ("v_h", "v_b", "v_s", "v_u", "v_y", "touchdown_velocity")},
    **{c: "m/s2" for c in ("a_h", "a_b", "a_s", "a_u", "a_y")},
    **{c: "N" for c in ("tire_force", "seat_force", "stop_force")},
    **{c: "1" for c in ("contact", "seat_contact")},
    "time": "s",
}


@dataclass
class Result:
    """Time series of a run: ``time`` [s] and ``signals[name]`` (see COLUMNS)."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(unknown_name_message("signal", name, ("time", *self.signals))) from None

    def to_csv(
        self,
        path: str | os.PathLike,
        columns: tuple[str, ...] = COLUMNS,
        sidecar: Mapping | None = None,
    ) -> Path:
        """Write a CSV with a header row, ``time`` first; atomically (write, then rename).

        ``sidecar``: settings to describe in ``<path>.json`` with the column units
        (:func:`write_sidecar`); None writes no sidecar.
        """
        out = write_csv_atomic(path, {"time": self.time, **{c: self[c] for c in columns}})
        if sidecar is not None:
            write_sidecar(out, ("time", *columns), UNITS, text_columns=[], **sidecar)
        return out


def progress_bar(
    total: float | None = None, desc: str = "", unit: str = "it", enabled: bool = True, **kw
):
    """A tqdm bar on stderr, shown only when stderr is a terminal (and ``enabled``).

    Nothing is printed when the output goes to a file or a pipe (logs, CI).
    """
    from tqdm import tqdm  # optional-looking but declared: imported only when a bar is wanted

    kw.setdefault("leave", False)
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        dynamic_ncols=True,
        disable=None if enabled else True,
        **kw,
    )


#: Most rows a run may produce (a run beyond it is refused before it starts: at
#: 24 columns of doubles, time and COLUMNS, 1e7 rows are 1.9 GB in memory and more on disk).
MAX_ROWS = 10_000_000


def check_time_grid(
    start_time: float,
    stop_time: float,
    step: float,
    output_every: int = 1,
    step_name: str = "communication step",
) -> int:
    """The number of whole steps on the grid start + k step up to ``stop_time`` [s]
    (inclusive within 1e-9 step); ValueError naming the time, step or ``output_every``
    that is outside its allowed range, or a run of more than MAX_ROWS output rows."""
    if not (isinstance(start_time, numbers.Real) and math.isfinite(start_time)):
        raise ValueError(
            f"start time = {start_time!r} s is outside its allowed range: a finite time"
        )
    if not (isinstance(step, numbers.Real) and math.isfinite(step) and step > 0):
        raise ValueError(f"{step_name} = {step!r} s is outside its allowed range (0, inf) s")
    if not (
        isinstance(stop_time, numbers.Real) and math.isfinite(stop_time) and stop_time > start_time
    ):
        raise ValueError(
            f"stop time = {stop_time!r} s must be finite and > start time {start_time:g} s"
        )
    if not (isinstance(output_every, int) and output_every >= 1):
        raise ValueError(f"output_every = {output_every!r} must be an integer >= 1")
    n_steps = int(math.floor((stop_time - start_time) / step + 1e-9))
    if not (n_rows := n_steps // output_every + 1) <= MAX_ROWS:
        raise ValueError(
            f"stop time {stop_time:g} s, {step_name} {step:g} s, output every {output_every} "
            f"step(s) give {n_rows:.3g} output rows; at most {MAX_ROWS:.0e} are "
            f"allowed (use a shorter run or a larger output step)"
        )
    return n_steps


def check_force(value: object, name: str = "F_act") -> float:
    """A finite force [N] as a float; ValueError naming ``name`` otherwise."""
    try:
        force = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} N is not a number") from None
    if not math.isfinite(force):
        raise ValueError(f"{name} = {value!r} N is outside its allowed range: a finite force")
    return force


def check_writable_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """The path of a file that can be written, checked before any work is done.

    FileNotFoundError if its directory does not exist, IsADirectoryError if it
    is a directory, PermissionError if the directory cannot be written (tried
    for real with a temporary file: permission bits do not stop root, but a
    read-only or special file system does).
    """
    path, parent = _file_target(path, what)
    check_writable_dir(parent, f"{what} {str(path)!r}: directory")
    return path


def _file_target(path: str | os.PathLike, what: str) -> tuple[Path, Path]:
    """(path, its directory); FileNotFoundError / IsADirectoryError as check_writable_file."""
    path = Path(path)
    parent = path.parent  # (a bare file name's is ".")
    if not parent.is_dir():
        raise FileNotFoundError(f"{what} {str(path)!r}: directory {str(parent)!r} does not exist")
    if path.is_dir():
        raise IsADirectoryError(f"{what} {str(path)!r} is a directory; give a file name")
    return path, parent


def check_writable_dir(
    path: str | os.PathLike, what: str = "output directory", create: bool = False
) -> Path:
    """A directory that exists (or, with ``create``, is created) and can be written."""
    path = Path(path)
    if create:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise NotADirectoryError(
                f"{what} {str(path)!r} exists and is not a directory"
            ) from None
        except OSError as exc:
            raise PermissionError(
                f"{what} {str(path)!r} cannot be created: {exc.strerror or exc}"
            ) from None
    if not path.is_dir():
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".qcfmu-write-test.", dir=path)
    except OSError as exc:
        raise PermissionError(
            f"{what} {str(path)!r} is not writable: {exc.strerror or exc}"
        ) from None
    os.close(fd)
    os.unlink(tmp)
    return path


#: The lock file a run keeps in its output folder while it writes there.
LOCK_NAME = ".qcfmu.lock"


class FolderInUse(ValueError):
    """Another process is writing into the output folder."""


@contextlib.contextmanager
def locked_folder(path: str | os.PathLike, what: str = "--out"):
    """The output folder of a run: created if need be, writable, and this process's alone.

    A lock file (:data:`LOCK_NAME`, an ``fcntl`` lock holding the process id and
    command) is kept in the folder while the block runs and removed after it.
    A second run into the same folder is refused at once (:class:`FolderInUse`,
    naming the folder and the other process), instead of computing everything
    twice; a lock left by a killed run is free again (the lock dies with its process).
    """
    folder = check_writable_dir(path, what, create=True)
    lock = folder / LOCK_NAME
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            raise FolderInUse(
                f"{what} {str(folder)!r} is in use by another qcfmu run "
                f"(process {holder or 'unknown'}); wait for it to finish or choose another {what}"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:  # else the holder removed the file after we opened it: try again
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}: {' '.join(sys.argv)}\n".encode(), 0)
        yield folder
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)


def _create_temporary(folder: Path, prefix: str) -> tuple[int, str]:
    """(fd, path) of a new file in ``folder`` with the mode the umask gives (0644 for 022).

    ``tempfile.mkstemp`` makes 0600 files, which a rename would keep: colleagues
    could not read the results.  This creates the file exclusively (O_EXCL)
    with mode 0666, which the kernel masks with the umask, as ``open`` does.
    """
    for _ in range(100):
        name = str(folder / f"{prefix}{secrets.token_hex(4)}.tmp")
        try:
            return os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), name
        except FileExistsError:
            continue
    raise FileExistsError(f"cannot create a temporary file in {str(folder)!r}")


def write_atomic(path: str | os.PathLike, data: str | bytes | Iterable[str]) -> Path:
    """Write ``data`` to ``path`` via a temporary file beside it and a rename.

    ``data``: text, bytes, or an iterable of text chunks (written as they come).

    Readers see the old file or the new one, never a half-written one; on any
    error the temporary file is removed and the old file is left as it was.
    The file gets the mode the umask gives (as ``open`` would).  PermissionError
    if the directory is not writable.
    """
    path, parent = _file_target(path, "output file")
    try:
        fd, tmp = _create_temporary(parent, f".{path.name}.")
    except OSError as exc:
        raise PermissionError(
            f"cannot write {str(path)!r}: directory {str(parent)!r} is not "
            f"writable ({exc.strerror or exc})"
        ) from None
    try:
        if isinstance(data, bytes):
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        else:
            with os.fdopen(fd, "w", newline="") as fh:
                fh.writelines([data] if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_sidecar(csv_path: str | os.PathLike, columns, units: Mapping[str, str], **about) -> Path:
    """``<csv>.json`` beside a CSV: its columns with their units, and ``about`` (settings).

    The CSV keeps its plain column names; this file makes the units and the
    settings discoverable from the result files themselves.  ``text_columns``
    lists the columns that hold words (``numpy.loadtxt`` needs ``usecols``).
    """
    csv_path = Path(csv_path)
    columns = list(columns)
    doc = {
        "csv": csv_path.name,
        "columns": columns,
        "units": {c: units.get(c, "") for c in columns},
        **about,
    }
    return write_atomic(
        csv_path.with_name(csv_path.name + ".json"), json.dumps(doc, indent=2, default=str) + "\n"
    )


def read_sidecar(csv_path: str | os.PathLike) -> dict | None:
    """The settings :func:`write_sidecar` wrote beside ``csv_path`` (None if it has none).

    ValueError naming the file if it is there but is not a JSON object.
    """
    path = Path(csv_path)
    path = path.with_name(path.name + ".json")
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"settings file {str(path)!r} cannot be read: {exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"settings file {str(path)!r} does not hold a JSON object")
    return doc


def write_csv_atomic(path: str | os.PathLike, table: Mapping[str, np.ndarray]) -> Path:
    """Write columns to ``path`` as CSV, atomically (:func:`write_atomic`)."""
    names = list(table)
    data = np.column_stack([np.asarray(table[n], dtype=float) for n in names])
    # repr() is the shortest text that reads back as the same double.
    lines = itertools.chain(
        [",".join(names) + "\n"], (",".join(map(repr, row)) + "\n" for row in data.tolist())
    )
    return write_atomic(path, lines)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a CSV with a header row into {column: array}.

    Numeric columns are float arrays; a column holding words (a study table's
    ``comfort_h``, ``road_class``) is an array of str.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"CSV file {str(path)!r} does not exist")
    with open(path, newline="") as fh:
        header = [h.strip() for h in next(csv.reader(fh), [])]
    if not header:
        raise ValueError(f"CSV file {str(path)!r} is empty or has no header row")
    try:  # all numbers (a time history): the fast path
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError:
        pass
    else:
        if data.size and data.shape[1] != len(header):
            raise ValueError(
                f"CSV file {str(path)!r}: {data.shape[1]} columns but {len(header)} names"
            )
        return {h: (data[:, i] if data.size else np.zeros(0)) for i, h in enumerate(header)}
    with open(path, newline="") as fh:
        body = [r for r in list(csv.reader(fh))[1:] if r]
    bad = next((i for i, r in enumerate(body) if len(r) != len(header)), None)
    if bad is not None:
        raise ValueError(
            f"CSV file {str(path)!r}: line {bad + 2} has {len(body[bad])} "
            f"columns but the header names {len(header)}"
        )
    out = {}
    for i, name in enumerate(header):
        cells = [r[i] for r in body]
        try:
            out[name] = np.array([float(c) for c in cells], dtype=float)
        except ValueError:
            out[name] = np.array(cells, dtype=str)
    return out


def markdown_table(
    header: Iterable[str], rows: Iterable[Iterable[str]], align: str = ""
) -> list[str]:
    """A Markdown table (lines): the ``header`` cells, the rule and one line per row of cells;
    ``align``: a letter per column, ``r`` for a right-aligned one (default: all left)."""
    header = list(header)
    rule = ["---:" if a == "r" else "---" for a in align.ljust(len(header), "l")]
    return [_cells(header), "|" + "".join(f"{r}|" for r in rule), *(_cells(r) for r in rows)]


def _cells(cells: Iterable[str]) -> str:
    return "| " + " | ".join(cells) + " |"
