"""Everything ``build_fmu.py`` and ``qcfmu build`` write: the FMUs, then the SSP files made from them."""

from __future__ import annotations

from pathlib import Path

from qcfmu.cosim.ssp import export_default
from qcfmu.fmu.build import DEFAULT_DEST, build_fmus


def build_all(dest: str | Path = DEFAULT_DEST) -> list[Path]:
    """Build the FMUs into ``dest``, then the SSP of the paper's default case from them
    (``dest/QuarterCarOnBump.ssp``, see :mod:`qcfmu.cosim.ssp`); return the paths written."""
    dest = Path(dest)
    return build_fmus(dest) + [export_default(dest)]
