"""``python -m vkvol``: the ``vkvol`` command."""

import sys

from .cli.main import main

sys.exit(main())
