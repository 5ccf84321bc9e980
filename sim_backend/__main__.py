"""`python -m sim_backend ...`: see sim_backend.cli."""

import sys

from sim_backend.cli import main

sys.exit(main())
