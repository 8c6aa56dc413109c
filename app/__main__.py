"""``python -m dualgait``: the command line."""

import sys

from dualgait.cli import main

sys.exit(main())
