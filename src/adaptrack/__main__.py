"""``python -m adaptrack`` runs the command line."""

import sys

from adaptrack.cli.main import main

sys.exit(main())
