"""The errors PROACT raises on purpose, so that a caller can tell bad input from a bug.

`InputError` and its subclasses mean "what you gave PROACT is wrong": a file that is missing a
field, a value out of range, an unknown name on the command line. Their message names the file,
field or value. The ``proact`` command prints them as one ``proact: error:`` line; every other
exception is a programming error and keeps its traceback.

`InputError` is also a `ValueError`, so code written against the plain ``ValueError`` of earlier
versions still catches it.
"""

from __future__ import annotations

__all__ = ["ConfigError", "DataFileError", "InputError", "ProactError"]


class ProactError(Exception):
    """Base of every error PROACT raises on purpose."""


class InputError(ProactError, ValueError):
    """Bad user input: an argument, a parameter value, a layout, a name that does not exist."""


class ConfigError(InputError):
    """A configuration file (YAML/JSON: parameters, robot file, cohort, layout) that is invalid."""


class DataFileError(InputError):
    """A data file (trial, dataset index, log, checkpoint, record) that is unreadable or wrong."""
