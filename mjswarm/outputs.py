"""Output paths checked before work, and safe writes (a staged file or folder moved into place).

Every command checks its outputs with :func:`check_outputs` before it flies or tunes anything, so
that a path it cannot write is one line of bad input; results are written to a temporary file or
folder first and then published (:func:`publish`, :func:`publish_folder`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

from mjswarm.errors import ConfigError


def check_output_file(path: str | Path, what: str, created: list[Path] | None = None) -> None:
    """Raise ConfigError unless a file can be written at ``path``, found by trying it.

    Missing folders are made (appended to ``created``); a missing file is created and removed
    again, an existing regular file is opened for appending (nothing written), an existing special
    file (``/dev/null``, a FIFO) must be writable. Permission bits are not trusted (root ignores
    them; a read-only or virtual file system does not), the attempt is.
    """
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(f"{what} {path}: is a folder, expected a file")
        if p.exists():
            if not p.is_file():
                if not os.access(p, os.W_OK):
                    raise ConfigError(f"{what} {path}: file is not writable")
                return
            with open(p, "ab"):
                return
        if p.is_symlink():
            raise ConfigError(f"{what} {path}: is a dangling symbolic link")
        _make_folder(p.parent, what, path, created)
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)  # the probe: the file itself
        os.close(fd)
        p.unlink()
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot write there ({_reason(err)})") from None


def check_output_dir(path: str | Path, what: str, created: list[Path] | None = None) -> None:
    """Raise ConfigError unless ``path`` is, or is made, a folder a probe file can be written in."""
    p = Path(path)
    try:
        if p.exists() and not p.is_dir():
            raise ConfigError(f"{what} {path}: exists and is not a folder")
        _make_folder(p, what, path, created)
        fd, probe = tempfile.mkstemp(prefix=".mjswarm-probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot write there ({_reason(err)})") from None


def _reason(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _make_folder(folder: Path, what: str, path: str | Path, created: list[Path] | None) -> None:
    """Make ``folder`` and its missing parents, recording each one made in ``created``."""
    q = folder if str(folder) else Path(".")
    missing: list[Path] = []
    while not q.is_dir():
        if q.is_symlink() and not q.exists():
            raise ConfigError(f"{what} {path}: {q} is a dangling symbolic link")
        if q.exists():
            raise ConfigError(f"{what} {path}: {q} is a file, not a folder")
        missing.append(q)
        if q.parent == q:
            break
        q = q.parent
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            if not d.is_dir():
                raise ConfigError(f"{what} {path}: {d} is a file, not a folder") from None
            continue
        except OSError as err:
            why = _reason(err)
            raise ConfigError(f"{what} {path}: cannot create the folder {d} ({why})") from None
        if created is not None:
            created.append(d)


def check_outputs(
    files: Iterable[tuple[str, str | Path | None]] = (),
    dirs: Iterable[tuple[str, str | Path | None]] = (),
    inputs: Sequence[str | Path | None] = (),
) -> None:
    """Check every output before any work by making it: ``(what, path)`` pairs; None is skipped.

    Output files must be distinct and none may be an input; then each folder is made and probed
    (:func:`check_output_dir`) and each file tried (:func:`check_output_file`). The folders made
    stay for the work; if any output fails, the folders this call made are removed again.

    Raises:
        ConfigError: naming the first output that cannot be written.
    """
    files = [(what, path) for what, path in files if path is not None]
    dirs = [(what, path) for what, path in dirs if path is not None]
    seen: dict[Path, str] = {}
    sources = {Path(p).resolve(): str(p) for p in inputs if p is not None}
    for what, path in files:
        key = Path(path).resolve()
        if key in sources:
            raise ConfigError(f"{what} {path}: would overwrite the input file {sources[key]}")
        if key in seen and key != Path(os.devnull):
            raise ConfigError(f"{what} {path}: same file as {seen[key]}")
        seen[key] = what
    created: list[Path] = []
    try:
        for what, path in dirs:
            check_output_dir(path, what, created)
        for what, path in files:
            check_output_file(path, what, created)
    except ConfigError:
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass
        raise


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
