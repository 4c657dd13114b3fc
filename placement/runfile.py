"""``placement.runfile`` is :mod:`placement.run.runfile`: the same module, under its first path."""

import sys

from placement.run import runfile as _module

sys.modules[__name__] = _module
