"""Measured road profiles from files: a CSV ``distance,elevation`` or an OpenCRG ``.crg``.

This module defines the *input* of the ``profile`` road (docs/roads.md): the samples
(x_i, e_i), distance x along the road and elevation e, in metres, x strictly
increasing.  It does not interpolate them: the road FMU (:mod:`qcfmu.core.road`) and the
exact reference (:mod:`qcfmu.reference`) each build the road from the samples their own
way.  It is bundled into the road FMUs (standard library and numpy only).

CSV: UTF-8 text, comma-separated, a header line naming the columns ``distance`` and
``elevation`` (any order, other columns ignored), then one sample a line.  Lines that
start with ``#`` are comments.  Blank lines may end the file, not interrupt the data.

OpenCRG (the ASAM format, ``$CT`` / ``$ROAD_CRG`` / ``$KD_DEFINITION`` header, then the
data after the ``$$$$`` line, in LRFI, LDFI, KRBI or KDBI): the elevation along the
reference line (v = 0) at u = REFERENCE_LINE_START_U + i REFERENCE_LINE_INCREMENT, i.e.
the long section at v = 0, or the two long sections either side of it interpolated
linearly in v (what OpenCRG's evaluation does between sections), plus the reference
line's own height when the file has a slope channel or a start slope (integrated as
OpenCRG's loader does; banking adds nothing at v = 0).  Heading and curvature do not
change the height along the line.  Modifiers (``$ROAD_CRG_MODS``) and references to
other files (``$ROAD_CRG_FILE``) are refused: apply them with the OpenCRG tools first.

A bad file raises :class:`ProfileFileError`, one line naming the file, the line (or the
record of a binary file) and the problem.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass

import numpy as np

from .parameters import ParameterError

#: Fewest samples of a profile.
MIN_SAMPLES = 2
#: Most samples of a profile (memory and the FMU's start-up time stay small).
MAX_SAMPLES = 2_000_000
_CRG_FORMATS = {"LRFI": (10, False), "LDFI": (20, False), "KRBI": (4, True), "KDBI": (8, True)}


class ProfileFileError(ParameterError):
    """A profile file cannot be read: the message names the file, the line and the problem."""


@dataclass(frozen=True, eq=False)
class MeasuredProfile:
    """The samples of a profile file: distance [m] (strictly increasing) and elevation [m].

    ``kind`` is ``"csv"`` or ``"crg"``; ``sha256`` the file's checksum (hex).
    """

    path: str
    kind: str
    distance: np.ndarray
    elevation: np.ndarray
    sha256: str

    @property
    def extent(self) -> float:
        """Length of road the samples cover [m]: last distance minus the first."""
        return float(self.distance[-1] - self.distance[0])


def csv_text(distance, elevation) -> str:
    """The profile CSV of the samples (header distance,elevation; every digit kept)."""
    rows = zip(np.asarray(distance, float).tolist(), np.asarray(elevation, float).tolist())
    return "distance,elevation\n" + "".join(f"{x!r},{e!r}\n" for x, e in rows)


def _fail(path: str, where: str, problem: str) -> ProfileFileError:
    return ProfileFileError(f"profile file {path}: {where}: {problem}")


_CACHE: dict[tuple[str, int, int], MeasuredProfile] = {}


def read_profile(path: str | os.PathLike) -> MeasuredProfile:
    """The samples of the profile file ``path`` (CSV or OpenCRG, told apart by content).

    Cached per (absolute path, modification time, size): a RoadSpec built again for the
    same file does not read it again.
    """
    name = os.path.abspath(os.fspath(path))
    try:
        st = os.stat(name)
        key = (name, st.st_mtime_ns, st.st_size)
        if key in _CACHE:
            return _CACHE[key]
        with open(name, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise ProfileFileError(
            f"profile file {name}: cannot be read ({exc.strerror or exc})"
        ) from None
    kind = "crg" if _looks_like_crg(data) else "csv"
    x, e = (_read_crg if kind == "crg" else _read_csv)(name, data)
    _check_samples(name, x)
    for a in (x, e):
        a.setflags(write=False)
    out = MeasuredProfile(name, kind, x, e, hashlib.sha256(data).hexdigest())
    if len(_CACHE) >= 16:
        _CACHE.clear()
    _CACHE[key] = out
    return out


def _check_samples(name: str, x: np.ndarray) -> None:
    if x.size < MIN_SAMPLES:
        raise _fail(
            name,
            "end of file",
            f"{x.size} sample{'s' if x.size != 1 else ''}; a profile needs at least "
            f"{MIN_SAMPLES} (distance, elevation)",
        )
    if x.size > MAX_SAMPLES:
        raise _fail(name, "end of file", f"{x.size} samples; at most {MAX_SAMPLES} are read")


# -- CSV ----------------------------------------------------------------------------


def _text(name: str, data: bytes) -> str:
    if b"\0" in data:
        raise _fail(
            name,
            "line 1",
            "not a text file: neither a profile CSV (header distance,elevation) nor an "
            "OpenCRG file ($CT ... $ROAD_CRG ... $KD_DEFINITION)",
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise _fail(
            name,
            f"line {line}",
            "not UTF-8 text: neither a profile CSV (header distance,elevation) nor an OpenCRG file",
        ) from None


def _number(name: str, lineno: int, column: str, text: str) -> float:
    text = text.strip()
    if not text:
        raise _fail(name, f"line {lineno}", f"no {column} (an empty field: a gap in the data)")
    try:
        value = float(text)
    except ValueError:
        raise _fail(name, f"line {lineno}", f"{column} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise _fail(name, f"line {lineno}", f"{column} {text!r} is not a finite number")
    return value


def _read_csv(name: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    lines = _text(name, data).splitlines()
    header_at = None
    for i, line in enumerate(lines):
        if line.strip() and not line.lstrip().startswith("#"):
            header_at = i
            break
    if header_at is None:
        raise _fail(name, "line 1", "empty: a profile CSV has the header distance,elevation")
    header = [h.strip().lower() for h in lines[header_at].split(",")]
    missing = [c for c in ("distance", "elevation") if c not in header]
    if missing:
        shown = lines[header_at].strip()
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        raise _fail(
            name,
            f"line {header_at + 1}",
            f"no column {' or '.join(repr(c) for c in missing)} in the header {shown!r} "
            f"(a profile CSV has the header distance,elevation, in metres)",
        )
    ix, ie = header.index("distance"), header.index("elevation")
    need = max(ix, ie) + 1
    xs: list[float] = []
    es: list[float] = []
    gap_at = None
    for i in range(header_at + 1, len(lines)):
        line = lines[i]
        lineno = i + 1
        if not line.strip():
            gap_at = gap_at or lineno
            continue
        if line.lstrip().startswith("#"):
            continue
        if gap_at is not None:
            raise _fail(name, f"line {gap_at}", "a blank line inside the data (a gap in the data)")
        fields = line.split(",")
        if len(fields) < need:
            col = "distance" if len(fields) <= ix else "elevation"
            raise _fail(
                name,
                f"line {lineno}",
                f"{len(fields)} field{'s' if len(fields) != 1 else ''}, no {col} (a gap in the "
                f"data; the header names {len(header)} columns)",
            )
        x = _number(name, lineno, "distance", fields[ix])
        e = _number(name, lineno, "elevation", fields[ie])
        if xs and not x > xs[-1]:
            what = "repeats" if x == xs[-1] else "is less than"
            raise _fail(
                name,
                f"line {lineno}",
                f"distance {x!r} m {what} the distance {xs[-1]!r} m before it (distances "
                f"must increase strictly)",
            )
        xs.append(x)
        es.append(e)
        if len(xs) > MAX_SAMPLES:
            break
    return np.array(xs, dtype=float), np.array(es, dtype=float)


# -- OpenCRG ------------------------------------------------------------------------


def _looks_like_crg(data: bytes) -> bool:
    """A text header that opens with ``$CT`` or holds an OpenCRG section keyword."""
    head = data[:65536].lstrip().upper()
    return head.startswith(b"$CT") or b"\n$ROAD_CRG" in head or b"\n$KD_DEFINITION" in head


@dataclass
class _CrgHeader:
    road: dict[str, tuple[float, int]]  # key -> (value, line)
    fmt: str
    fmt_line: int
    channels: list[tuple[str, float | None, int]]  # (kind, v or section number, line)
    index_sections: bool
    data_start: int  # byte offset of the data
    data_line: int  # line number of the first data line (text formats)


def _split_header(name: str, data: bytes) -> tuple[list[tuple[int, str]], int, int]:
    """The header's lines (number, text without comments) and the data's byte offset."""
    lines: list[tuple[int, str]] = []
    pos, lineno = 0, 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        text = data[pos:end].rstrip(b"\r").decode("latin-1")
        lineno += 1
        pos = end + 1
        if text.startswith("$$$$"):
            return lines, pos, lineno + 1
        lines.append((lineno, text))
    return lines, -1, lineno


def _crg_header(name: str, data: bytes) -> _CrgHeader:
    lines, data_start, data_line = _split_header(name, data)
    section = None
    road: dict[str, tuple[float, int]] = {}
    fmt, fmt_line = "KRBI", 0
    channels: list[tuple[str, float | None, int]] = []
    modes = set()
    for lineno, text in lines:
        if text.startswith("$"):
            word = text[1:].split("!")[0].strip().upper()
            section = word if word and word[0].isalpha() else None
            if section in ("ROAD_CRG_MODS", "ROAD_CRG_FILE"):
                raise _fail(
                    name,
                    f"line {lineno}",
                    f"the ${section} section is not supported (qcfmu reads the data as "
                    f"stored: apply modifiers and file references with the OpenCRG tools "
                    f"first)",
                )
            continue
        if section == "CT" or text.startswith("*"):
            continue
        body = text.split("!")[0].strip()
        if not body:
            continue
        if section == "ROAD_CRG":
            key, eq, value = body.partition("=")
            if not eq:
                raise _fail(name, f"line {lineno}", f"{body!r} is not KEY = VALUE")
            try:
                road[key.strip().lower()] = (float(value.strip().replace("D", "E")), lineno)
            except ValueError:
                raise _fail(
                    name, f"line {lineno}", f"{key.strip()} = {value.strip()!r} is not a number"
                ) from None
        elif section == "KD_DEFINITION":
            if body.startswith("#:"):
                fmt, fmt_line = body[2:6].upper(), lineno
                if fmt not in _CRG_FORMATS:
                    raise _fail(
                        name,
                        f"line {lineno}",
                        f"data format {body[2:].strip()!r} is not one of {', '.join(_CRG_FORMATS)}",
                    )
            elif body.upper().startswith("D:"):
                kind, where, mode = _channel(name, lineno, body[2:])
                channels.append((kind, where, lineno))
                if mode:
                    modes.add(mode)
    if len(modes) > 1:
        raise _fail(
            name,
            "$KD_DEFINITION",
            "long sections are given both by position ('at v =') and by number",
        )
    if not any(k == "z" for k, _, _ in channels):
        raise _fail(name, "$KD_DEFINITION", "no long section (D:long section ...) defined")
    if data_start < 0:
        raise _fail(
            name, f"line {data_line}", "an OpenCRG header without the $$$$ line before the data"
        )
    return _CrgHeader(road, fmt, fmt_line, channels, "number" in modes, data_start, data_line)


def _channel(name: str, lineno: int, text: str) -> tuple[str, float | None, str]:
    """(kind, v position or section number, 'position' | 'number' | '') of a D: line."""
    low = text.lower()
    if "long section" in low:
        rest = low.split("long section", 1)[1]
        mode = "position" if "at v" in rest else "number"
        if mode == "position":
            rest = rest.split("=", 1)[1] if "=" in rest else ""
        number = rest.split(",")[0].strip()
        try:
            where = float(number)
        except ValueError:
            raise _fail(
                name, f"line {lineno}", f"long section position {number!r} is not a number"
            ) from None
        return "z", where, mode
    if "reference line" in low:
        rest = low.split("reference line", 1)[1].split(",")[0].strip()
        for kind in ("slope", "banking", "phi", "x", "y", "u"):
            if rest.startswith(kind):
                return kind, None, ""
    raise _fail(name, f"line {lineno}", f"unknown channel definition {text.strip()!r}")


def _records(name: str, data: bytes, head: _CrgHeader) -> tuple[np.ndarray, list[str]]:
    """The data as an (rows, channels) array, and where each row starts ('line N'...)."""
    width, binary = _CRG_FORMATS[head.fmt]
    n = len(head.channels)
    body = data[head.data_start :]
    if binary:
        per_row = width * n
        rows = len(body) // per_row
        code = ">f4" if width == 4 else ">f8"
        with np.errstate(invalid="ignore"):  # NaN placeholders convert to NaN
            values = np.frombuffer(body[: rows * per_row], dtype=code).astype(float)
        table = values.reshape(rows, n)
        # Kernel formats pad the last 80-byte record with NaN: drop whole-NaN rows at the end.
        while table.shape[0] and np.all(np.isnan(table[-1])):
            table = table[:-1]
        where = [
            f"record {i + 1} (byte {head.data_start + i * per_row})" for i in range(len(table))
        ]
        return table, where
    per_line = 80 // width
    lines_per_row = -(-n // per_line)
    text = body.decode("latin-1").splitlines()
    table_rows, where = [], []
    i = 0
    while i < len(text):
        if not text[i].strip():
            i += 1
            continue
        start = i
        fields: list[str] = []
        for _ in range(lines_per_row):
            if i >= len(text):
                raise _fail(
                    name, f"line {head.data_line + start}", "the last data row is incomplete"
                )
            line = text[i].ljust(per_line * width)
            fields += [line[k * width : (k + 1) * width] for k in range(per_line)]
            i += 1
        row = []
        for field in fields[:n]:
            s = field.strip()
            if not s or s.startswith("*"):  # OpenCRG: "**unused**" reads as 0, a gap as NaN
                row.append(0.0 if s == "**unused**" else math.nan)
                continue
            try:
                row.append(float(s.replace("D", "E").replace("d", "e")))
            except ValueError:
                raise _fail(
                    name, f"line {head.data_line + start}", f"{s!r} is not a number"
                ) from None
        table_rows.append(row)
        where.append(f"line {head.data_line + start}")
    return np.array(table_rows, dtype=float).reshape(len(table_rows), n), where


def _read_crg(name: str, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    head = _crg_header(name, data)
    table, where = _records(name, data, head)
    road = head.road
    if "reference_line_increment" not in road:
        raise _fail(name, "$ROAD_CRG", "no REFERENCE_LINE_INCREMENT (the spacing in u)")
    inc, inc_line = road["reference_line_increment"]
    if not inc > 0:
        raise _fail(name, f"line {inc_line}", f"REFERENCE_LINE_INCREMENT = {inc!r} is not > 0")
    rows = table.shape[0]
    if rows < MIN_SAMPLES:
        raise _fail(name, "data", f"{rows} cross sections; a profile needs at least {MIN_SAMPLES}")
    u0 = road.get("reference_line_start_u", (0.0, 0))[0]
    if "reference_line_end_u" in road:
        u1, u1_line = road["reference_line_end_u"]
        expected = int(round((u1 - u0) / inc)) + 1
        if expected != rows:
            raise _fail(
                name,
                f"line {u1_line}",
                f"u runs from {u0:g} to {u1:g} m by {inc:g} m ({expected} cross sections), "
                f"but the data holds {rows}",
            )
    kinds = [k for k, _, _ in head.channels]
    u = table[:, kinds.index("u")] if "u" in kinds else u0 + inc * np.arange(rows)
    z_cols = [(w, i) for i, (k, w, _) in enumerate(head.channels) if k == "z"]
    if head.index_sections:
        z_cols = _positions_from_numbers(name, road, z_cols)
    z_cols.sort()
    e = _at_v0(name, table, z_cols, where)
    if "slope" in kinds:
        slope = table[:, kinds.index("slope")]
        _check_finite(name, slope, where, "reference line slope is NaN (a gap in the data)")
    e = e + _reference_line_z(table, kinds, road, inc)
    _check_finite(name, u, where, "reference line u is not a number (NaN)")
    steps = np.diff(u)
    bad = np.nonzero(~(steps > 0))[0]
    if bad.size:
        k = bad[0] + 1
        raise _fail(
            name, where[k], f"u = {u[k]!r} m does not increase from {u[k - 1]!r} m before it"
        )
    return np.asarray(u, dtype=float), np.asarray(e, dtype=float)


def _positions_from_numbers(name, road, z_cols):
    """'long section N' -> v = LONG_SECTION_V_RIGHT + (N - 1) LONG_SECTION_V_INCREMENT."""
    n = len(z_cols)
    right = road.get("long_section_v_right", (None, 0))[0]
    left = road.get("long_section_v_left", (None, 0))[0]
    if "long_section_v_increment" in road:
        dv = road["long_section_v_increment"][0]
    elif right is not None and left is not None and n > 1:
        dv = (left - right) / (n - 1)
    else:
        raise _fail(
            name,
            "$ROAD_CRG",
            "long sections by number need LONG_SECTION_V_INCREMENT (or both "
            "LONG_SECTION_V_RIGHT and LONG_SECTION_V_LEFT)",
        )
    if right is None:  # centred on the reference line (OpenCRG's minimalist files)
        right = -dv * (n - 1) / 2.0 if left is None else left - dv * (n - 1)
    out = []
    for k, (number, col) in enumerate(z_cols):
        if number != k + 1:
            raise _fail(name, "$KD_DEFINITION", f"long section {number:g} is not number {k + 1}")
        out.append((right + k * dv, col))
    return out


def _at_v0(name, table, z_cols, where) -> np.ndarray:
    """The grid's height at v = 0: its long section there, or the two either side of it."""
    vs = [v for v, _ in z_cols]
    exact = [col for v, col in z_cols if abs(v) <= 1e-9]
    if exact:
        used = [(exact[0], 1.0)]
    else:
        below = [(v, c) for v, c in z_cols if v < 0]
        above = [(v, c) for v, c in z_cols if v > 0]
        if not below or not above:
            raise _fail(
                name,
                "$KD_DEFINITION",
                f"the long sections span v = {min(vs):g} .. {max(vs):g} m: the reference line "
                f"v = 0 is outside them",
            )
        (va, ca), (vb, cb) = below[-1], above[0]
        wa = vb / (vb - va)
        used = [(ca, wa), (cb, 1.0 - wa)]
    e = np.zeros(table.shape[0])
    for col, weight in used:
        values = table[:, col]
        _check_finite(
            name, values, where, "elevation at the reference line is NaN (a gap in the data)"
        )
        e += weight * values
    return e


def _check_finite(name: str, values: np.ndarray, where: list[str], problem: str) -> None:
    """ProfileFileError naming the first row of ``values`` that is not finite, if any."""
    bad = np.nonzero(~np.isfinite(values))[0]
    if bad.size:
        raise _fail(name, where[bad[0]], problem)


def _reference_line_z(table, kinds, road, inc) -> np.ndarray:
    """The reference line's own height from its slope, integrated as OpenCRG's loader does."""
    rows = table.shape[0]
    start_s = road.get("reference_line_start_s", (0.0, 0))[0]
    has_channel = "slope" in kinds
    if not has_channel and start_s == 0.0:
        return np.zeros(rows)
    slope = table[:, kinds.index("slope")] if has_channel else np.full(rows, start_s)
    z0 = road.get("reference_line_start_z", (0.0, 0))[0]
    z = np.empty(rows)
    if "reference_line_end_z" in road:  # backward from the end, then a blended forward pass
        z[-1] = road["reference_line_end_z"][0]
        for i in range(rows - 1, 0, -1):
            z[i - 1] = z[i] - slope[i] * inc
        z[0] = z0
        for i in range(rows - 2):
            f = i / (rows - 1)
            z[i + 1] = (1.0 - f) * (z[i] + slope[i + 1] * inc) + f * z[i + 1]
        return z
    z[0] = z0
    for i in range(rows - 1):
        z[i + 1] = z[i] + slope[i + 1] * inc
    return z
