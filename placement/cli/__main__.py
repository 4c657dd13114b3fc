"""``python -m placement.cli``: the ``imuopt`` command."""

import sys

from placement.cli import main

sys.exit(main())
