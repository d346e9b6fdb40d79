"""pythonfmu slave script of RoadProfile.fmu (an FMU source, not a package module).

Imports the FMU's own package by its placeholder name ``qcfmu_fmu`` (see qcfmu_quartercar.py).
Interface (qcfmu_fmu.fmu.interface.ROAD_PROFILE): parameters profile (1=bump,
2=step, 3=pothole, 4=trapezoid, 5=iso8608, 6=sine, 7=profile, 8=hump, 9=table,
10=cushion), height, length, speed, distance, ramp; outputs z, v, a (right-hand limits
at breakpoints) and next_break; then the iso8608 parameters roughness, seed, waves,
n_min, n_max; then the measured profile's interpolation and profile_file (a String:
empty means the profile file this FMU carries in resources/, if it was made by
``qcfmu road-fmu``: then its defaults are that profile's, see
qcfmu_fmu.fmu.interface.measured_road_info).

The lifecycle, the value table, the fault policy and the FMU state are the
base class's (qcfmu_fmu.fmu.slave.Slave, docs/faults.md); this class binds the
interface to qcfmu_fmu.core.road.Road.
"""

import json
import os
from typing import TYPE_CHECKING

from qcfmu_fmu.core.parameters import ParameterError, profile_name
from qcfmu_fmu.core.road import NO_BREAK, Road, RoadSpec
from qcfmu_fmu.fmu.interface import (
    MEASURED_FILE,
    MEASURED_META,
    ROAD_PROFILE_INFO,
    measured_road_info,
)

if TYPE_CHECKING:  # the type checker reads the base class where the FMU's copy comes from
    from qcfmu.fmu.slave import Slave
else:
    from qcfmu_fmu.fmu.slave import Slave

_INFO = ROAD_PROFILE_INFO
#: The parameters that are RoadSpec fields of the same name (profile is a code here, and
#: profile_file the measured profile's only).
_FIELDS = tuple(
    v.name
    for v in _INFO.variables
    if v.causality == "parameter" and v.name not in ("profile", "profile_file")
)


def _measured_meta(resources):
    """What a road FMU made by qcfmu road-fmu was made from (its resources), or None."""
    if not resources:
        return None
    try:
        with open(os.path.join(resources, MEASURED_META), encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        return None


class RoadProfile(Slave):
    info = _INFO
    description = _INFO.description

    def __init__(self, **kwargs):
        meta = _measured_meta(kwargs.get("resources"))
        if meta is not None:  # an FMU of a measured profile: its defaults and descriptions
            self.info = measured_road_info(meta)
        super().__init__(**kwargs)

    def build(self):
        """The Road of the current parameters."""
        profile = profile_name(self.p["profile"])
        fields = {n: self.p[n] for n in _FIELDS}
        if profile == "profile":  # its length is its samples' extent
            fields.update(length=None, profile_file=self._profile_file())
        return Road(RoadSpec(profile=profile, **fields))

    def _profile_file(self) -> str:
        """The profile_file parameter, or (empty) the profile this FMU carries."""
        given = str(self.p["profile_file"])
        if given or not self.resources:
            return given
        for name in sorted(os.listdir(self.resources)):
            if os.path.splitext(name)[0] == MEASURED_FILE:
                return os.path.join(self.resources, name)
        raise ParameterError(
            "profile = 7 (the measured profile) needs profile_file: this FMU carries no "
            "profile of its own (make one with qcfmu road-fmu PROFILE)"
        )

    def compute_outputs(self):
        road = self.built()
        return [0.0, 0.0, 0.0, NO_BREAK] if road is None else road.sample(self.time)

    def advance(self, t, h):
        road = self.model
        if road is None:  # built when the outputs are next needed
            self.dirty = True
        else:  # the outputs at the new time t + h now: a master reads them every step
            self.vals[self.outputs] = road.sample(t + h)
            self.dirty = False
        return True

    def restore(self, state):
        # The Road object is not stored: it is a pure function of the parameters,
        # rebuilt from them when the outputs are next needed.
        self.model = None
