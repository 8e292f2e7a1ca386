"""Errors navgis raises for bad input. The CLI and GUI turn them into one-line messages.

Each class mixes in the builtin it specialises, so callers may catch either.
"""

from __future__ import annotations


class NavgisError(Exception):
    """Base of every error navgis reports to a user."""


class InputError(NavgisError, ValueError):
    """An input file or value is not what was expected; the message names it."""


class FormatError(InputError):
    """A file is not in the format its name or content claims."""


class ConfigError(InputError):
    """A configuration file or key is invalid."""


class ProcessingError(NavgisError, RuntimeError):
    """A stage could not produce a result from valid-looking input."""


class OutputError(NavgisError, OSError):
    """An output could not be written (exists, unwritable, disk full)."""


class DeviceError(NavgisError, OSError):
    """A sensor is missing, unplugged, or answers outside its protocol; the message names the port."""
