"""`python -m cosim` runs the zts command line."""

import sys

from cosim.cli import main

sys.exit(main())
