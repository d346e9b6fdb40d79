"""Resumable, append-as-you-go CSV storage of a study's rows.

One CSV per study (``speed.csv``, ``damping.csv``, ``roughness.csv``,
``control.csv``, the optimiser's ``evaluations.csv``, ...), one row per case,
keyed by the case parameters: by default (:data:`KEY`) ``(length [m], speed_kmh
[km/h], K_s [N/m], C_s [N.s/m])``; a study with other axes gives its own key
columns (a text column, such as the optimiser's ``source``, may be one).
Beside it:

- ``<name>.settings.json``: everything that is fixed over the study (bump,
  car parameters, communication step, columns, FMU checksums).  Rows are only
  reused when the settings of the new run equal these; otherwise the store
  refuses (``restart=True`` starts a new file instead).
- ``<name>.failures.json``: the cases that failed in the last run, with their
  parameters and the FMU's message (removed when none failed).

Rows are appended and flushed as cases finish, so an interrupted run keeps
what finished; a partial last line (a killed writer) is dropped on reopening.
:meth:`RowStore.finalize` rewrites the file sorted by key, atomically
(:func:`qcfmu.results.write_atomic`).  Floats are written with ``repr`` so
they read back bit for bit.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from qcfmu.results import write_atomic

KEY = ("length", "speed_kmh", "K_s", "C_s")
#: Metrics whose co-simulation / reference relative gap goes into a bump row's ``max_rel_gap``.
GAP_METRICS = (
    "rms_a_h",
    "rms_a_b",
    "rms_a_s",
    "max_abs_z_h",
    "rms_tire_deflection",
    "max_abs_tire_deflection",
)
#: The columns of every study CSV that hold integers and text (the others hold floats).
INT_COLUMNS = frozenset(
    {"contact_lost", "roughness", "seed", "road", "law", "eval", "generation", "feasible"}
)
STR_COLUMNS = frozenset(
    {"comfort_h", "comfort_b", "road_class", "class", "source", "error", "check_error"}
)


def key_of(values: Iterable, key: Iterable[str] = KEY) -> tuple:
    """A case key ``values`` (in the order of the ``key`` columns) as stored: floats, text."""
    return tuple(v if k in STR_COLUMNS else float(v) for k, v in zip(key, values))


def row_key(row: Mapping, key: Iterable[str] = KEY) -> tuple:
    """The case key of a row (default (length, speed_kmh, K_s, C_s))."""
    key = tuple(key)
    return key_of((row[k] for k in key), key)


def _format(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, int, np.integer)):
        return str(int(value))
    return repr(float(value))


def _parse(column: str, text: str):
    if column in STR_COLUMNS:
        return text
    if column in INT_COLUMNS:
        return int(float(text))
    return float(text)


def _line(columns: Iterable[str], row: Mapping) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_format(row[c]) for c in columns])
    return buf.getvalue()


def write_rows(path: str | os.PathLike, columns: Iterable[str], rows: Iterable[Mapping]) -> Path:
    """A table of study rows (e.g. a summary of the stored ones) to ``path``, atomically."""
    columns = list(columns)
    return write_atomic(path, [",".join(columns) + "\n", *(_line(columns, r) for r in rows)])


def relative(path: str | os.PathLike, out: str | os.PathLike) -> str:
    """A file's path in a report in folder ``out``: relative to it if inside, else as is."""
    path = Path(path)
    return (path.relative_to(out) if path.is_relative_to(out) else path).as_posix()


def read_rows(path: str | os.PathLike) -> tuple[list[str], list[dict], int]:
    """(header, rows, n_dropped) of a study CSV; incomplete or unparsable lines are dropped."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"study CSV {str(path)!r} does not exist")
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if not lines:
        return [], [], 0
    header = next(csv.reader([lines[0]]))
    rows, dropped = [], 0
    for line in lines[1:]:
        if not line.endswith("\n"):  # a partial last line: the writer was killed
            dropped += 1
            continue
        fields = next(csv.reader([line]), [])
        if len(fields) != len(header):
            dropped += 1
            continue
        try:
            rows.append({c: _parse(c, f) for c, f in zip(header, fields)})
        except ValueError:
            dropped += 1
    return header, rows, dropped


def settings_diff(old: Mapping, new: Mapping, prefix: str = "") -> list[str]:
    """Human-readable differences between two settings dicts (nested)."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k, "<missing>"), new.get(k, "<missing>")
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += settings_diff(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}: file has {a!r}, this run has {b!r}")
    return out


class RowStore:
    """The rows of one study in ``<out>/<name>.csv`` (see the module docstring)."""

    def __init__(
        self,
        out_dir: str | os.PathLike,
        name: str,
        columns: Iterable[str],
        settings: Mapping,
        restart: bool = False,
        key: Iterable[str] = KEY,
    ):
        self.dir = Path(out_dir)
        if not self.dir.is_dir():
            raise FileNotFoundError(f"output directory {str(self.dir)!r} does not exist")
        self.name = name
        self.columns = list(columns)
        self.key = tuple(key)
        if not set(self.key) <= set(self.columns):
            raise ValueError(f"columns must include the key columns {', '.join(self.key)}")
        # JSON round trip: tuples become lists, so a reloaded file compares equal.
        self.settings = json.loads(json.dumps(dict(settings)))
        self.path = self.dir / f"{name}.csv"
        self.settings_path = self.dir / f"{name}.settings.json"
        self.failures_path = self.dir / f"{name}.failures.json"
        self.rows: dict[tuple, dict] = {}
        self.dropped = 0
        self.failures: list[dict] = []
        self._fh = None
        self._open(restart)

    def _open(self, restart: bool) -> None:
        if restart:
            for p in (self.path, self.settings_path, self.failures_path):
                p.unlink(missing_ok=True)
        if self.path.exists():
            if not self.settings_path.is_file():
                raise ValueError(
                    f"{self.path} exists but {self.settings_path.name} (its settings) does not, "
                    f"so its rows cannot be checked; rerun with --restart to start a new file"
                )
            old = json.loads(self.settings_path.read_text())
            diff = settings_diff(old, self.settings)
            if diff:
                raise ValueError(
                    f"{self.path} was made with other settings ({'; '.join(diff[:4])}"
                    f"{'; ...' if len(diff) > 4 else ''}); rerun with --restart to start a new "
                    f"file, or choose another --out"
                )
            header, rows, self.dropped = read_rows(self.path)
            if header and header != self.columns:
                raise ValueError(
                    f"{self.path} has columns {header}, expected {self.columns}; "
                    f"rerun with --restart to start a new file"
                )
            for r in rows:
                self.rows[row_key(r, self.key)] = r
            write_rows(self.path, self.columns, self.sorted_rows())  # drops a partial line
        else:
            write_atomic(self.settings_path, json.dumps(self.settings, indent=2) + "\n")
            write_rows(self.path, self.columns, [])
        self._fh = open(self.path, "a", newline="")

    def __contains__(self, key) -> bool:
        return key_of(key, self.key) in self.rows

    def get(self, key) -> dict | None:
        """The stored row of case key ``key`` (None if there is none)."""
        return self.rows.get(key_of(key, self.key))

    def append(self, row: Mapping) -> None:
        """Add one finished case: appended to the CSV and flushed at once."""
        full = {c: row[c] for c in self.columns}
        self._fh.write(_line(self.columns, full))
        self._fh.flush()
        self.rows[row_key(full, self.key)] = {c: _parse(c, _format(full[c])) for c in self.columns}

    def add_failure(self, failure: Mapping) -> None:
        """Record a failed case (parameters and message); the file is rewritten each time."""
        self.failures.append(dict(failure))
        write_atomic(self.failures_path, json.dumps(self.failures, indent=2) + "\n")

    def finalize(self) -> Path:
        """Close the append handle and rewrite the CSV sorted by key (atomically)."""
        self.close()
        write_rows(self.path, self.columns, self.sorted_rows())
        if not self.failures:
            self.failures_path.unlink(missing_ok=True)
        return self.path

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def sorted_rows(self) -> list[dict]:
        return [self.rows[k] for k in sorted(self.rows)]
