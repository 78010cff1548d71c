"""Run the command line: ``python -m hdtfusion``."""

import sys

from .app.cli import main

sys.exit(main())
