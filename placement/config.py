"""``placement.config`` is :mod:`placement.run.config`: the same module, under its first path."""

import sys

from placement.run import config as _module

sys.modules[__name__] = _module
