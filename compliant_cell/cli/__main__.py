"""``python -m compliant_cell.cli``: the ``cell`` command (as the tests start it)."""

import sys

from . import main

sys.exit(main())
