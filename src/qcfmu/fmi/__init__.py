"""FMI glue: the two FMUs' interfaces, their pythonfmu slaves and the builder.

- :mod:`qcfmu.fmi.interface` -- every fact of both FMU interfaces (names, value
  references, causality, units, defaults, dependencies), derived from
  :mod:`qcfmu.parameters`.
- ``quartercar_slave.py`` / ``roadprofile_slave.py`` -- the pythonfmu slave
  scripts (FMU sources; not imported by the package itself).
- :mod:`qcfmu.fmi.model_description` -- completes pythonfmu's XML (units,
  ranges, ModelStructure with InitialUnknowns, fixed GUID and date).
- :mod:`qcfmu.fmi.build` -- the reproducible builder behind ``build_fmu.py``.
"""
