"""``python -m vkvol.cli`` is ``vkvol``."""

import sys

from .main import main

sys.exit(main())
