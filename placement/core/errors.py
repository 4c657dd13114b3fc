"""Errors that name a user's mistake and its fix.

The CLI turns these (and ``ValueError``/``KeyError``/``FileNotFoundError`` raised for bad input)
into one line and exit code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import pickle


class ImuoptError(Exception):
    """Base class of the library's own errors about input, configuration or files."""


class InputError(ImuoptError, ValueError):
    """A value, file or option is wrong; the message says which and how to fix it."""


class IncompatibleError(ImuoptError, TypeError):
    """Two parts cannot work together (e.g. an attribution strategy with a scorer that has no
    model), or a parameter has the wrong type."""


class CorruptFileError(InputError):
    """A file exists but cannot be read (truncated, not the expected format)."""


class UnsafePickleError(InputError, pickle.UnpicklingError):
    """A pickle names a global outside the allowed numpy/scipy/chumpy set: refused unread."""


class ConfigError(InputError):
    """A configuration value is wrong; ``field`` is its dotted path (``data.window``)."""

    def __init__(self, path: str, problem: str):
        super().__init__(f"{path}: {problem}")
        self.field = path
        self.problem = problem

    def under(self, prefix: str, section: str = "") -> ConfigError:
        """The same error for a field read from elsewhere: ``section.`` swapped for
        ``prefix.`` (a benchmark entry's ``datasets[0].params`` for ``data.params``)."""
        field = self.field.removeprefix(section) if section else self.field
        return ConfigError(f"{prefix}{field}", self.problem)
