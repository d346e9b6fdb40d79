"""``python -m qcfmu``: the command line."""

from qcfmu.cli.app import main

raise SystemExit(main())
