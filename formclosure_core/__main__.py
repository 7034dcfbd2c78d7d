"""Run the ``formclosure`` command line: ``python -m formclosure_core``."""

import sys

from formclosure_core.cli import main

sys.exit(main())
