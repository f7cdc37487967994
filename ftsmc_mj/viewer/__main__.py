"""``python -m ftsmc_mj.viewer``."""

import sys

from .app import main

sys.exit(main())
