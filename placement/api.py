"""``placement.api`` is :mod:`placement.run.api`: the same module, under its first path."""

import sys

from placement.run import api as _module

sys.modules[__name__] = _module
