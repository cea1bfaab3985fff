"""The small exception hierarchy for user-facing errors.

Every error a user can cause (bad config, unknown name, missing file, wrong model) is a `CoilerError`;
the CLI prints its message as one line and exits with code 2. Messages name the element, the value and
the rule, e.g. ``configs/fibers/fiber_0p6.yaml: field 'length_m': expected a number > 0, got -1``.
"""


class CoilerError(Exception):
    """Base class of user-facing errors (printed as one line, exit code 2)."""


class ConfigError(CoilerError, ValueError):
    """A config file is missing, unreadable, or has a wrong/unknown field."""


class UnknownNameError(CoilerError, KeyError):
    """An unknown fiber, task, controller or model name."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain
        return str(self.args[0]) if self.args else ""


class DataError(CoilerError, ValueError):
    """A dataset or model file is missing fields, has wrong shapes/NaNs, or does not fit."""


class UsageError(CoilerError):
    """A command-line argument is missing or out of range (argparse's own complaints included)."""
