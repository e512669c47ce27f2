"""``python -m ptac_cosim.cli ...``: the ``ptac-cosim`` command line."""

import sys

from . import main

sys.exit(main())
