"""Shared command-line plumbing: argument parsers whose errors are one line, and exit statuses.

Exit status of every CLI: 0 done; 2 bad input (one line on stderr, nothing run, nothing written);
3 the work was done and its result printed, but an output could not be written (one line names it).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import NoReturn

EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 3


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (``prog: error: ...``) and exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print the problem on one line, no usage block, and exit 2."""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {' '.join(message.split())}\n")


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to a flag's help, unless there is no default or the help has one."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if (
            "default" in text
            or action.default in (None, False, argparse.SUPPRESS)
            or not action.option_strings
        ):
            return text
        return f"{text} (default: %(default)s)"


def bad_input(prog: str, message: str) -> int:
    """Print ``prog: error: message`` on one line to stderr; return the exit status 2."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return EXIT_BAD_INPUT


def write_failed(prog: str, what: str, path: str | Path, err: OSError, note: str = "") -> int:
    """Say on one line that ``what`` could not be written to ``path``; return exit status 3."""
    reason = err.strerror or str(err)
    tail = f"; {note}" if note else ""
    print(f"{prog}: error: could not write {what} {path} ({reason}){tail}", file=sys.stderr)
    return EXIT_WRITE_FAILED
