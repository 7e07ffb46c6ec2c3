"""``python -m sb3_stitch.cli``: the ``sb3-stitch`` command."""

import sys

from sb3_stitch.cli import main

sys.exit(main())
