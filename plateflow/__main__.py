"""`python -m plateflow` is the `plateflow` command."""

import sys

from .runners.cli import main

sys.exit(main())
