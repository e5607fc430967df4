"""``python -m socialdrive``: the command line (``socialdrive.cli``)."""

import sys

from .cli import main

sys.exit(main())
