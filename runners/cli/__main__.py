"""python -m plateflow.runners.cli: the plateflow command."""

import sys

from . import main

sys.exit(main())
