"""``placement.stats`` is :mod:`placement.evaluation.stats`: the same module, under its first
path."""

import sys

from placement.evaluation import stats as _module

sys.modules[__name__] = _module
