"""Run the ``formclosure`` command line: ``python -m formclosure_core``."""

import sys

from formclosure_core.documents.cli import main

sys.exit(main())
