"""``python -m vkvol``: the ``vkvol`` command."""

import sys

from .cli import main

sys.exit(main())
