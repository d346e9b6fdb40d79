"""Everything ``build_fmu.py`` and ``qcfmu build`` write: the FMUs, then the SSP files made from them."""

from __future__ import annotations

from pathlib import Path

from qcfmu.cosim.ssp import export_default, export_skyhook
from qcfmu.fmu.build import build_fmus, default_dest


def build_all(dest: str | Path | None = None) -> list[Path]:
    """Build the FMUs into ``dest`` (default: the checkout's fmus/), then the SSP of the
    paper's default case from them (``dest/QuarterCarOnBump.ssp``, and with skyhook-active
    control ``dest/QuarterCarSkyhook.ssp``, see :mod:`qcfmu.cosim.ssp`); return the paths
    written."""
    dest = default_dest() if dest is None else Path(dest)
    return build_fmus(dest) + [export_default(dest), export_skyhook(dest)]
