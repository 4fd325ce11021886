"""The package's exceptions: one root, so callers can catch everything twoarm-mj raises."""

from __future__ import annotations

import reprlib
from collections.abc import Iterable
from typing import Any

MAX_PROBLEMS = 20  # lines a ConfigError lists before one last line counts the rest
MAX_LINE = 500     # characters of one problem line (a key can be a megabyte long)


_REPR = reprlib.Repr()  # at most 12 items a level and 3 levels, whatever the value holds
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxset = 3, 12, 12, 8, 8
_REPR.maxstring = _REPR.maxother = _REPR.maxlong = 200


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for error messages: built with bounded work,
    so a value of 10^9 items (a YAML alias bomb) costs no more than one of a dozen."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class TwoArmError(Exception):
    """Root of every error raised by twoarm_mj."""


class ConfigError(TwoArmError):
    """Bad user input: a config file, a ``--set`` override or a value out of range.

    ``problems`` keeps at most ``MAX_PROBLEMS + 1`` lines of at most ``MAX_LINE`` characters:
    past that, the first ``MAX_PROBLEMS`` and a last line ``... and N more problems``.

    Args:
        problems: One line per problem, each naming the field, the value and what is allowed.
        more: Further problems that were counted but not written out (added to N).
    """

    def __init__(self, problems: Iterable[str], more: int = 0):
        lines = [str(p) for p in problems]
        total = len(lines) + more
        if more or total > MAX_PROBLEMS + 1:
            lines = lines[:MAX_PROBLEMS]
        if total > len(lines):
            lines.append(f"... and {total - len(lines)} more problem{'s' if total - len(lines) > 1 else ''}")
        self.problems = [p if len(p) <= MAX_LINE else p[:MAX_LINE - 3] + "..." for p in lines]
        super().__init__("\n".join(self.problems))


class UserFacingError(TwoArmError):
    """A failure the user can act on that is not bad input (e.g. no display for the viewer).

    The CLI prints its message on one line and exits 1, without a traceback.
    """
