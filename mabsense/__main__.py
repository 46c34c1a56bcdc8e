"""``python -m mabsense``: the ``mabsense`` command."""

import sys

from mabsense.cli import main

sys.exit(main())
