"""The package's exceptions: one root, so callers can catch everything twoarm-mj raises."""

from __future__ import annotations


class TwoArmError(Exception):
    """Root of every error raised by twoarm_mj."""


class ConfigError(TwoArmError):
    """Bad user input: a config file, a ``--set`` override or a value out of range.

    Args:
        problems: One line per problem, each naming the field, the value and what is allowed.
    """

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class UserFacingError(TwoArmError):
    """A failure the user can act on that is not bad input (e.g. no display for the viewer).

    The CLI prints its message on one line and exits 1, without a traceback.
    """
