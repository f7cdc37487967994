"""``python -m ftsmc_mj`` — see ``ftsmc_mj.cli``."""

import sys

from .cli import main

sys.exit(main())
