"""``python -m beamcart``: the command line (:mod:`beamcart.cli`)."""

from .apps.cli import main

raise SystemExit(main())
