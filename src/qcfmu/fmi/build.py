"""Reproducible build of QuarterCar.fmu and RoadProfile.fmu (behind build_fmu.py).

Steps for each FMU:

1. Stage the slave script and a copy of the qcfmu modules it needs, as the
   package ``qcfmu_fmu``, in a temporary folder.
2. Let pythonfmu's FmuBuilder build a first FMU from it (it adds its own
   Python support package and the platform binaries).
3. Rewrite the archive deterministically: complete the model description
   (model_description.complete), derive the GUID from the content, add
   ``resources/requirements.txt`` (what ``pythonfmu deploy`` installs) and the
   ``documentation/`` folder, and store the entries sorted, with fixed
   timestamps and permissions.

The same source (and the same pythonfmu and zlib) gives the same bytes;
tests/test_fmu_build.py fails when the committed FMUs under fmus/ are stale.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path

from . import model_description
from .interface import QUARTER_CAR_INFO, ROAD_PROFILE_INFO, FmuInfo

PACKAGE_DIR = Path(__file__).resolve().parents[1]       # src/qcfmu
FMI_DIR = PACKAGE_DIR / "fmi"
DEFAULT_DEST = PACKAGE_DIR.parents[1] / "fmus"           # repo/fmus

#: Modules of qcfmu bundled into each FMU (as package qcfmu_fmu).
BUNDLED = ("parameters.py", "road.py", "model.py", "fmi/interface.py", "fmi/slave_support.py")
RUNTIME_PACKAGE = "qcfmu_fmu"
REQUIREMENTS = "numpy>=1.24\n"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_GUID_NAMESPACE = uuid.UUID("6f0c2d3e-5b7a-4c1e-9d2f-3a8b9c0d1e2f")

FMUS: dict[str, tuple[FmuInfo, str]] = {
    "QuarterCar": (QUARTER_CAR_INFO, "qcfmu_quartercar.py"),
    "RoadProfile": (ROAD_PROFILE_INFO, "qcfmu_roadprofile.py"),
}


def _stage(folder: Path, script: str) -> Path:
    pkg = folder / RUNTIME_PACKAGE
    (pkg / "fmi").mkdir(parents=True)
    (pkg / "__init__.py").write_text(
        '"""Copy of the qcfmu modules this FMU runs (see qcfmu.fmi.build)."""\n')
    (pkg / "fmi" / "__init__.py").write_text("")
    for rel in BUNDLED:
        shutil.copyfile(PACKAGE_DIR / rel, pkg / rel)
    target = folder / script
    shutil.copyfile(FMI_DIR / script, target)
    return target


def _purge_modules() -> None:
    for name in list(sys.modules):
        if name.split(".")[0] in (RUNTIME_PACKAGE, "qcfmu_quartercar", "qcfmu_roadprofile"):
            del sys.modules[name]


def _raw_build(script_path: Path, out_dir: Path) -> Path:
    from pythonfmu.builder import FmuBuilder

    old_flag = sys.dont_write_bytecode
    sys.dont_write_bytecode = True
    try:
        return Path(FmuBuilder.build_FMU(script_path, dest=out_dir,
                                         project_files=[script_path.parent / RUNTIME_PACKAGE]))
    finally:
        sys.dont_write_bytecode = old_flag
        _purge_modules()
        sys.path[:] = [p for p in sys.path if p != str(script_path.parent)]


def _documentation(info: FmuInfo) -> dict[str, bytes]:
    from .documentation import render

    return {f"documentation/{name}": data for name, data in render(info).items()}


def _write_zip(path: Path, entries: dict[str, bytes]) -> None:
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    with zipfile.ZipFile(tmp, "w") as zf:
        for name in sorted(entries):
            zi = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = (0o644 << 16)
            zi.create_system = 3
            zf.writestr(zi, entries[name], compresslevel=9)
    tmp.replace(path)


def build_one(identifier: str, dest: Path) -> Path:
    """Build fmus/<identifier>.fmu into ``dest``; return its path."""
    info, script = FMUS[identifier]
    with tempfile.TemporaryDirectory(prefix="qcfmu_build_") as tmp:
        tmp = Path(tmp)
        staged = _stage(tmp / "src", script)
        raw = _raw_build(staged, tmp / "out")
        with zipfile.ZipFile(raw) as zf:
            entries = {n: zf.read(n) for n in zf.namelist() if not n.endswith("/")}
    md = entries.pop("modelDescription.xml")
    entries["resources/requirements.txt"] = REQUIREMENTS.encode()
    entries.update(_documentation(info))
    draft = model_description.complete(md, info)
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + hashlib.sha256(entries[name]).digest())
    digest.update(draft)
    guid = "{" + str(uuid.uuid5(_GUID_NAMESPACE, digest.hexdigest())) + "}"
    entries["modelDescription.xml"] = model_description.complete(md, info, guid)
    dest.mkdir(parents=True, exist_ok=True)
    out = dest / f"{identifier}.fmu"
    _write_zip(out, entries)
    return out


def build_all(dest: str | Path = DEFAULT_DEST) -> list[Path]:
    """Build both FMUs into ``dest`` (default: the repository's fmus/)."""
    dest = Path(dest)
    return [build_one(name, dest) for name in FMUS]
