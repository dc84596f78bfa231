"""Shared command-line plumbing: one-line errors, output paths checked before work, safe writes.

Exit status of every CLI: 0 done; 2 bad input (one line on stderr, nothing run, nothing written);
3 the work was done and its result printed, but an output could not be written (one line names it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NoReturn

from mjswarm.errors import ConfigError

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


def check_output_file(path: str | Path, what: str) -> None:
    """Raise ConfigError unless a file can be written at ``path`` (folders may be missing).

    Nothing is created. An existing file must be writable and not a folder; otherwise the nearest
    existing ancestor must be a writable folder (missing folders are created when writing).
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{what} {path}: is a folder, expected a file")
        if p.exists():
            if not os.access(p, os.W_OK):
                raise ConfigError(f"{what} {path}: file is not writable")
            return
        if p.is_symlink():
            raise ConfigError(f"{what} {path}: is a dangling symbolic link")
        _check_creatable(p.parent, what, path)
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot write there ({err.strerror})") from None


def check_output_dir(path: str | Path, what: str) -> None:
    """Raise ConfigError unless ``path`` is, or can be created as, a writable folder."""
    p = Path(path)
    try:
        if p.exists():
            if not p.is_dir():
                raise ConfigError(f"{what} {path}: exists and is not a folder")
            if not os.access(p, os.W_OK | os.X_OK):
                raise ConfigError(f"{what} {path}: folder is not writable")
            return
        _check_creatable(p.parent, what, path)
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot write there ({err.strerror})") from None


def _check_creatable(folder: Path, what: str, path: str | Path) -> None:
    q = folder if str(folder) else Path(".")
    while not q.exists():
        if q.is_symlink():
            raise ConfigError(f"{what} {path}: {q} is a dangling symbolic link")
        if q.parent == q:
            break
        q = q.parent
    if not q.is_dir():
        raise ConfigError(f"{what} {path}: {q} is a file, not a folder")
    if not os.access(q, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: cannot create files in {q} (permission denied)")


def check_outputs(
    files: Iterable[tuple[str, str | Path | None]] = (),
    dirs: Iterable[tuple[str, str | Path | None]] = (),
    inputs: Sequence[str | Path | None] = (),
) -> None:
    """Check every output before any work: ``(what, path)`` pairs; None paths are skipped.

    Output files must be writable (:func:`check_output_file`), distinct, and none may be an input.

    Raises:
        ConfigError: naming the first output that cannot be written.
    """
    for what, path in dirs:
        if path is not None:
            check_output_dir(path, what)
    seen: dict[Path, str] = {}
    sources = {Path(p).resolve(): str(p) for p in inputs if p is not None}
    for what, path in files:
        if path is None:
            continue
        check_output_file(path, what)
        key = Path(path).resolve()
        if key in sources:
            raise ConfigError(f"{what} {path}: would overwrite the input file {sources[key]}")
        if key in seen and key != Path(os.devnull):
            raise ConfigError(f"{what} {path}: same file as {seen[key]}")
        seen[key] = what


def publish(staged: str | Path, target: str | Path) -> None:
    """Copy the finished file ``staged`` to ``target`` so that ``target`` is never half-written.

    A regular target is replaced atomically (copy next to it, then rename); an existing special
    file (``/dev/null``, a FIFO) is written in place. Missing folders are created.

    Raises:
        OSError: the target could not be written (``staged`` is left untouched).
    """
    target = Path(target)
    if target.exists() and not target.is_file():
        with open(staged, "rb") as src, open(target, "wb") as out:
            shutil.copyfileobj(src, out)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    part = target.with_name(f".{target.name}.{os.getpid()}.part")
    try:
        shutil.copyfile(staged, part)
        os.replace(part, target)
    except BaseException:
        part.unlink(missing_ok=True)
        raise


def publish_folder(staged: str | Path, target: str | Path) -> None:
    """:func:`publish` every file of the folder ``staged`` into the folder ``target``.

    Raises:
        OSError: naming (``filename``) the target file that could not be written.
    """
    for src in sorted(Path(staged).iterdir()):
        dst = Path(target) / src.name
        try:
            publish(src, dst)
        except OSError as err:
            raise OSError(err.errno, err.strerror, str(dst)) from err
