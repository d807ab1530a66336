"""``python -m study ...``: the ``study`` command where console scripts are not on PATH."""

import sys

from study.cli import main

sys.exit(main())
