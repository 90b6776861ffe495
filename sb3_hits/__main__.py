"""``python -m sb3_hits``: the ``sb3-hits`` command line."""

import sys

from sb3_hits.cli import main

sys.exit(main())
