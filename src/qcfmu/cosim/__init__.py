"""Co-simulation: the coupled system, the fmpy master, the libcosim engine and SSP files."""
