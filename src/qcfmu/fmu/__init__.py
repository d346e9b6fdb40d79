"""FMU glue: the FMUs' interfaces, the pythonfmu slave base and slaves, and the builder."""
