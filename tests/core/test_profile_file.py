"""The profile-file reader (qcfmu.core.profile_file): CSV and OpenCRG, and every bad file.

The OpenCRG files here are written by :func:`write_crg` from the format as documented
(the OpenCRG user manual and the header comments of its sample files): header
sections, then the data after the ``$$$$`` line, in LRFI/LDFI text (10 or 20
characters a number, 8 or 4 a line, each row on lines of its own) or KRBI/KDBI binary
(big-endian float32/float64, rows back to back, the last 80-byte record filled with NaN).
qcfmu's reader also agrees with the OpenCRG C library (through pycrg 2.2) on OpenCRG's own
sample files to float32 rounding: docs/roads.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from qcfmu.core.parameters import ParameterError
from qcfmu.core.profile_file import ProfileFileError, read_profile
from qcfmu.core.road import RoadSpec


def write_csv(path, text: str):
    path.write_text(text)
    return path


def test_a_csv_is_read_with_its_distances_elevations_and_checksum(tmp_path):
    f = write_csv(
        tmp_path / "p.csv", "# measured 2026\ndistance,elevation\n0,0.01\n0.5,0.02\n1.25,-0.01\n"
    )
    m = read_profile(f)
    assert m.kind == "csv" and m.path == str(f)
    assert m.distance.tolist() == [0.0, 0.5, 1.25]
    assert m.elevation.tolist() == [0.01, 0.02, -0.01]
    assert m.extent == 1.25
    import hashlib

    assert m.sha256 == hashlib.sha256(f.read_bytes()).hexdigest()
    assert not m.distance.flags.writeable


def test_columns_in_any_order_and_extra_columns_are_fine(tmp_path):
    f = write_csv(tmp_path / "p.csv", "lane,Elevation, Distance\nL,0.1,2\nL,0.2,3\n\n\n")
    m = read_profile(f)
    assert m.distance.tolist() == [2.0, 3.0] and m.elevation.tolist() == [0.1, 0.2]


def test_a_changed_file_is_read_again(tmp_path):
    f = write_csv(tmp_path / "p.csv", "distance,elevation\n0,0\n1,0.1\n")
    assert read_profile(f).elevation[-1] == 0.1
    f.write_text("distance,elevation\n0,0\n1,0.2\n2,0.3\n")
    assert read_profile(f).elevation[-1] == 0.3


BAD_CSV = {
    "unsorted": ("distance,elevation\n0,0\n2,0.1\n1,0.2\n", "line 4: distance 1.0 m is less than"),
    "repeated": ("distance,elevation\n0,0\n1,0.1\n1,0.2\n", "line 4: distance 1.0 m repeats"),
    "nan": ("distance,elevation\n0,0\n1,nan\n", "line 3: elevation 'nan' is not a finite number"),
    "infinite": ("distance,elevation\n0,0\ninf,0\n", "line 3: distance 'inf' is not a finite"),
    "not a number": ("distance,elevation\n0,0\n1,1.2.3\n", "line 3: elevation '1.2.3' is not a"),
    "missing column": ("distance,height\n0,0\n1,0.1\n", "line 1: no column 'elevation'"),
    "no header": ("0,0\n1,0.1\n", "line 1: no column 'distance' or 'elevation'"),
    "empty field": ("distance,elevation\n0,0\n1,\n2,0.1\n", "line 3: no elevation (an empty"),
    "short row": ("distance,elevation\n0,0\n1\n2,0.1\n", "line 3: 1 field, no elevation"),
    "blank line": ("distance,elevation\n0,0\n\n2,0.1\n", "line 3: a blank line inside the data"),
    "one sample": ("distance,elevation\n0,0\n", "1 sample; a profile needs at least 2"),
    "empty": ("", "line 1: empty"),
    "a run of qcfmu simulate": (
        "time,z_h,z_b,z_s,z_u\n0,0,0,0,0\n",
        "line 1: no column 'distance' or 'elevation' in the header 'time,z_h,z_b,z_s,z_u'",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_a_bad_csv_gets_one_line_naming_the_file_the_line_and_the_problem(tmp_path, case):
    text, needle = BAD_CSV[case]
    f = write_csv(tmp_path / "bad.csv", text)
    with pytest.raises(ProfileFileError) as err:
        read_profile(f)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"profile file {f}: ")
    assert needle in msg, msg
    assert isinstance(err.value, ParameterError)  # the command line's exit status 2


@pytest.mark.parametrize(
    "data, needle",
    [
        (b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR", "line 1: not a text file"),
        (b"PK\x03\x04\x14\0\0\0\x08\0", "line 1: not a text file"),  # an FMU, a zip
        (b"distance,elevation\n0,\xff\xfe\n", "line 2: not UTF-8 text"),
    ],
)
def test_a_file_of_another_kind_is_named(tmp_path, data, needle):
    f = tmp_path / "road.csv"
    f.write_bytes(data)
    with pytest.raises(ProfileFileError, match=needle):
        read_profile(f)


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ProfileFileError, match=r"nothere.csv: cannot be read"):
        read_profile(tmp_path / "nothere.csv")


# -- OpenCRG -----------------------------------------------------------------------

_FORMATS = {"LRFI": (10, ">f4"), "LDFI": (20, ">f8"), "KRBI": (4, ">f4"), "KDBI": (8, ">f8")}


def write_crg(path, table, fmt="LRFI", road=None, channels=None, extra=""):
    """An OpenCRG file of ``table`` (rows: cross sections, columns: ``channels``)."""
    road = {"REFERENCE_LINE_START_U": 0.0, "REFERENCE_LINE_INCREMENT": 0.5, **(road or {})}
    if channels is None:
        channels = [f"D:long section at v = {v:.3f},m" for v in (-1.0, 0.0, 1.0)]
    head = ["$CT", "test file written from the OpenCRG format description", "$"]
    head += ["$ROAD_CRG", *(f"{k} = {v!r}" for k, v in road.items()), "$"]
    head += ["$KD_DEFINITION", f"#:{fmt}", *channels, "$", *extra.splitlines()]
    head.append("$$$$$$$$10$$$$$$$$20$$$$$$$$30$$$$$$$$40$$$$$$$$50$$$$$$$$60$$$$$$$$70$$$$$$$$80")
    width, code = _FORMATS[fmt]
    number = "10.7f" if width == 10 else "20.13e"
    table = np.asarray(table, dtype=float)
    if fmt.startswith("L"):
        per = 80 // width
        lines = []
        for row in table:
            cells = [("*" * width if np.isnan(x) else f"{x:{number}}") for x in row]
            lines += ["".join(cells[i : i + per]) for i in range(0, len(cells), per)]
        body = ("\n".join(lines) + "\n").encode("latin-1")
    else:
        values = table.ravel()
        pad = (-values.size * width) % 80 // width
        body = np.concatenate([values, np.full(pad, np.nan)]).astype(code).tobytes()
    path.write_bytes(("\n".join(head) + "\n").encode("latin-1") + body)
    return path


def grid(rows=7):
    u = 0.5 * np.arange(rows)
    return np.column_stack([np.sin(u), 0.01 * u, np.cos(u)])


@pytest.mark.parametrize("fmt", sorted(_FORMATS))
def test_crg_in_each_format_gives_the_long_section_on_the_reference_line(tmp_path, fmt):
    table = grid()
    m = read_profile(write_crg(tmp_path / "road.crg", table, fmt))
    assert m.kind == "crg"
    assert np.array_equal(m.distance, 0.5 * np.arange(7))
    tol = 1e-7 if fmt in ("LRFI", "KRBI") else 1e-14  # single precision: 7 digits
    assert np.max(np.abs(m.elevation - table[:, 1])) < tol


def test_crg_between_long_sections_interpolates_linearly_in_v(tmp_path):
    table = grid()
    channels = [f"D:long section at v = {v},m" for v in (-1.0, 0.5, 2.0)]
    m = read_profile(write_crg(tmp_path / "road.crg", table, "KDBI", channels=channels))
    expected = (0.5 * table[:, 0] + 1.0 * table[:, 1]) / 1.5  # v = 0 between -1 and 0.5
    assert np.allclose(m.elevation, expected, rtol=0, atol=1e-15)


def test_crg_sections_by_number_and_a_slope_channel(tmp_path):
    table = grid()
    slope = np.array([0.0, 0.02, 0.02, -0.01, 0.0, 0.03, 0.01])
    channels = ["D:reference line slope,m/m", *(f"D:long section {i},m" for i in (1, 2, 3))]
    road = {"LONG_SECTION_V_RIGHT": -1.0, "LONG_SECTION_V_INCREMENT": 1.0}
    f = write_crg(tmp_path / "road.crg", np.column_stack([slope, table]), "KDBI", road, channels)
    m = read_profile(f)
    # OpenCRG's loader: z_ref[i+1] = z_ref[i] + slope[i+1] * increment
    z_ref = np.concatenate([[0.0], np.cumsum(slope[1:] * 0.5)])
    assert np.allclose(m.elevation, table[:, 1] + z_ref, rtol=0, atol=1e-15)


def test_the_crg_binary_padding_is_not_data(tmp_path):
    table = grid(rows=5)  # 15 float32 = 60 bytes, padded with NaN to 80
    m = read_profile(write_crg(tmp_path / "road.crg", table, "KRBI"))
    assert m.distance.size == 5


BAD_CRG = {
    "no $$$$": (dict(), "without the $$$$ line"),
    "modifiers": (dict(extra="$ROAD_CRG_MODS\nSCALE_Z = 2\n$"), "$ROAD_CRG_MODS section is not"),
    "no increment": (dict(road={"REFERENCE_LINE_INCREMENT": None}), "no REFERENCE_LINE_INCREMENT"),
    "u range and rows disagree": (
        dict(road={"REFERENCE_LINE_END_U": 10.0}),
        "u runs from 0 to 10 m by 0.5 m (21 cross sections), but the data holds 7",
    ),
    "reference line outside the sections": (
        dict(channels=[f"D:long section at v = {v},m" for v in (0.5, 1.0, 1.5)]),
        "the reference line v = 0 is outside them",
    ),
    "unknown channel": (
        dict(channels=["D:long section at v = 0,m", "D:tire temperature,K", "D:x,m"]),
        "unknown channel definition 'tire temperature,K'",
    ),
    "bad format": (dict(fmt="XXXX"), "data format 'XXXX' is not one of"),
}


@pytest.mark.parametrize("case", sorted(BAD_CRG))
def test_a_bad_crg_file_is_named_with_the_line_and_the_problem(tmp_path, case):
    kw, needle = BAD_CRG[case]
    f = tmp_path / "bad.crg"
    road = kw.get("road")
    if road and None in road.values():
        write_crg(f, grid(), "LRFI")
        f.write_text(f.read_text().replace("REFERENCE_LINE_INCREMENT = 0.5\n", ""))
    elif case == "no $$$$":
        write_crg(f, grid(), "LRFI")
        f.write_text(f.read_text().replace("$$$$$$$$10", "**********"))
    elif case == "bad format":
        write_crg(f, grid(), "LRFI")
        f.write_text(f.read_text().replace("#:LRFI", "#:XXXX"))
    else:
        write_crg(f, grid(), "LRFI", **kw)
    with pytest.raises(ProfileFileError) as err:
        read_profile(f)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"profile file {f}: ")
    assert needle in msg, msg


def test_a_nan_on_the_reference_line_names_its_line_or_record(tmp_path):
    table = grid()
    table[4, 1] = np.nan
    f = write_crg(tmp_path / "t.crg", table, "LRFI")
    text_line = f.read_text().splitlines().index(f.read_text().splitlines()[-3]) + 1
    with pytest.raises(ProfileFileError, match=f"line {text_line}: elevation at the reference"):
        read_profile(f)
    f = write_crg(tmp_path / "b.crg", table, "KRBI")
    with pytest.raises(ProfileFileError, match="record 5 .byte [0-9]+.: elevation at the ref"):
        read_profile(f)


def test_a_nan_beside_the_reference_line_does_not_matter(tmp_path):
    table = grid()
    table[:, 0] = np.nan  # the right border, as measured grids often have
    assert np.array_equal(
        read_profile(write_crg(tmp_path / "t.crg", table, "KDBI")).elevation, table[:, 1]
    )


def test_a_road_spec_carries_the_file_and_its_checksum(tmp_path):
    f = write_csv(tmp_path / "p.csv", "distance,elevation\n10,0\n11,0.1\n13,0.0\n")
    spec = RoadSpec.from_kmh(36.0, profile="profile", profile_file=str(f))
    assert spec.length == 3.0 and spec.profile_sha256 == read_profile(f).sha256
    assert spec.t_leave == pytest.approx(spec.t_enter + 0.3)
    with pytest.raises(ParameterError, match="needs a profile file"):
        RoadSpec(profile="profile")
    with pytest.raises(ParameterError, match="applies to the measured profile"):
        RoadSpec(profile="bump", profile_file=str(f))
    with pytest.raises(ParameterError, match="interpolation = 'spline' is unknown"):
        RoadSpec(profile="profile", profile_file=str(f), interpolation="spline")


def test_samples_too_close_for_the_speed_are_refused(tmp_path):
    f = write_csv(tmp_path / "p.csv", "distance,elevation\n0,0\n1,0.1\n1.00001,0.1\n")
    with pytest.raises(ParameterError, match=r"samples at 1.0 and 1.00001 m"):
        RoadSpec.from_kmh(100.0, profile="profile", profile_file=str(f))
