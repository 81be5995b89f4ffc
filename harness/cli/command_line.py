"""What every command of the harness shares on its command line: a usage error is one line and
exit status 2, and an option whose value is a comma-separated list of numbers takes a value
that starts with a minus sign.

argparse reads an argument that starts with ``-`` as an option unless it looks like one
negative number written plainly (``-2.21``, not ``-1e-3``); ``--q -2.21,-1.64,...`` (the
paper's Fig. 1 configuration) then fails with "expected one argument". :class:`ArgumentParser`
knows which of its options take numbers (:meth:`ArgumentParser.add_numbers_argument`) and,
before argparse reads the command line, joins such an option and a following value that starts
with a minus sign and a digit, a point, ``inf`` or ``nan`` into one ``--option=value``
argument: what a user types is then what argparse already accepts, with nothing
argparse-internal overridden. Number lists are read by :func:`parse_numbers`, whose message
names the option.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

import numpy as np

from harness.errors import CommandLineError

# The start of a value, not of an option: a minus sign, then a digit, a point and a digit, or
# an infinity or NaN (which parse_numbers then refuses, naming the option).
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line usage errors and number-list options that take negative values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # Set before argparse's own constructor, which adds --help through add_argument.
        self._option_names: list[str] = []
        self._number_options: set[str] = set()
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        action = super().add_argument(*args, **kwargs)
        self._option_names.extend(action.option_strings)
        return action

    def add_numbers_argument(self, *flags: str, **kwargs: Any) -> argparse.Action:
        """An option whose value is a number (``type=float``) or comma-separated numbers (read
        later with :func:`parse_numbers`); ``--option -1,2`` and ``--option -1e-3`` work as
        ``--option=-1,2`` does."""
        action = self.add_argument(*flags, **kwargs)
        self._number_options.update(action.option_strings)
        return action

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        argv = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(self.join_negative_values(argv), namespace)

    def join_negative_values(self, argv: list[str]) -> list[str]:
        """``argv`` with every number-list option followed by a value that starts with a minus
        sign joined to it (``--q``, ``-2.21,...`` -> ``--q=-2.21,...``); the rest untouched,
        and nothing after ``--``."""
        out: list[str] = []
        i = 0
        while i < len(argv):
            token = argv[i]
            if token == "--":
                out.extend(argv[i:])
                break
            following = argv[i + 1] if i + 1 < len(argv) else None
            if following is not None and _NEGATIVE_VALUE.match(following) and self._takes_numbers(token):
                out.append(f"{token}={following}")
                i += 2
                continue
            out.append(token)
            i += 1
        return out

    def _takes_numbers(self, token: str) -> bool:
        """Whether ``token`` names a number-list option: exactly, or as the unique prefix of
        one of the parser's options that argparse would expand it to."""
        if not token.startswith("--") or "=" in token:
            return False
        if token in self._option_names:
            return token in self._number_options
        if not self.allow_abbrev:
            return False
        matches = [name for name in self._option_names if name.startswith(token)]
        return len(matches) == 1 and matches[0] in self._number_options

    def error(self, message: str) -> NoReturn:
        """A usage error: one line on stderr naming the command, exit status 2."""
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parse_numbers(text: str, option: str) -> np.ndarray:
    """The finite numbers of a comma-separated option value, e.g. ``-2.21,-1.64,0.5``.

    Raises:
        CommandLineError: an item is not a number, or not finite; the message names ``option``.
    """
    try:
        values = np.array([float(v) for v in text.split(",")], dtype=float)
    except ValueError:
        raise CommandLineError(f"{option}: not a comma-separated list of numbers: {text!r}") from None
    if not np.isfinite(values).all():
        raise CommandLineError(f"{option}: values must be finite, got {text!r}")
    return values
