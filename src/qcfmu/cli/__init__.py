"""The ``qcfmu`` command line (entry point :func:`qcfmu.cli.app.main`). Nothing in the package imports it."""
