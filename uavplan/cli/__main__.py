"""``python -m uavplan.cli`` runs the command line."""

import sys

from uavplan.cli import main

sys.exit(main())
