"""``python -m uavplan`` runs the command line."""

import sys

from uavplan.cli import main

sys.exit(main())
