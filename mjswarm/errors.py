"""Bad user input: the one exception type for it, and the one reader of input files that raises it.

Every YAML input (scenario, parameter, vehicle, compute profile) is read by :func:`read_yaml`, which
turns whatever can be wrong with a file into one :class:`ConfigError` naming the file: missing,
unreadable, a folder or another non-regular file (a FIFO, ``/dev/zero``), empty, larger than
:data:`MAX_INPUT_BYTES`, binary, not UTF-8, not YAML, several documents, tags beyond plain data
(``!!python/object``, ``!!binary``, custom ``!tags``), alias bombs ("billion laughs") or nesting
beyond :data:`MAX_YAML_NODES` / :data:`MAX_YAML_DEPTH`, duplicate keys, numbers too long to
convert, and NaN or infinity (no input field takes a non-finite number).
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path
from typing import Any

import yaml

MAX_INPUT_BYTES = 1 << 20  # 1 MiB; the largest shipped input is a few kB, 999 drones ~100 kB
MAX_YAML_NODES = 100_000  # nodes of a document with its aliases expanded
MAX_YAML_DEPTH = 64  # nesting of sequences and mappings

_TAG = "tag:yaml.org,2002:"
_PLAIN_TAGS = frozenset(_TAG + t for t in ("null", "bool", "int", "float", "str", "seq", "map"))
_MERGE = _TAG + "merge"  # the "<<" key of YAML 1.1 merges, allowed with the alias limits


class ConfigError(ValueError):
    """Invalid configuration; the message names the source, the field and what was expected.

    CLIs catch it, print its message on one line and exit with status 2.
    """


class _PlainLoader(yaml.SafeLoader):
    """SafeLoader without timestamps: dates stay strings, the validators say what they expected."""


_PlainLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != _TAG + "timestamp"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}


def read_input(path: str | Path, kind: str, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the input file ``path`` (a ``kind`` file, e.g. "scenario").

    Opens without blocking (a FIFO is refused, not waited on) and reads at most ``max_bytes`` + 1.

    Raises:
        ConfigError: the file is missing, unreadable, not a regular file or too large.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {kind} file ({err.strerror})") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise ConfigError(f"{path}: cannot read {kind} file (it is a folder)")
        if not stat.S_ISREG(mode):
            raise ConfigError(f"{path}: cannot read {kind} file (not a regular file)")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {kind} file ({err.strerror})") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise ConfigError(f"{path}: {kind} file larger than {max_bytes} bytes")
    return b"".join(chunks)


def read_text(path: str | Path, kind: str, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """The UTF-8 text of the input file ``path`` (a leading byte-order mark is dropped).

    Raises:
        ConfigError: as :func:`read_input`, or the file is binary, not UTF-8 or empty.
    """
    data = read_input(path, kind, max_bytes)
    if b"\x00" in data:
        raise ConfigError(f"{path}: {kind} file is binary, expected UTF-8 text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{path}: {kind} file is not UTF-8 text (byte {err.start}: {data[err.start]:#04x})"
        ) from None
    text = text.removeprefix("\ufeff")
    if not text.strip():
        raise ConfigError(f"{path}: {kind} file is empty")
    return text


def read_yaml(path: str | Path, kind: str) -> Any:
    """Parse the YAML file ``path`` (a ``kind`` file, e.g. "scenario") as plain data.

    Plain data: mappings with unique keys, sequences, strings, booleans, null, integers and finite
    floats, at most :data:`MAX_YAML_NODES` nodes (aliases expanded) nested at most
    :data:`MAX_YAML_DEPTH` deep.

    Raises:
        ConfigError: naming the file (and the field or line): see the module docstring.
    """
    text = read_text(path, kind)
    loader = None
    try:
        loader = _PlainLoader(text)
        node = loader.get_single_node()
        if node is None:
            raise ConfigError(f"{path}: {kind} file has no content (only comments)")
        _check_nodes(loader, node, str(path))
        return loader.construct_document(node)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = "" if mark is None else f" at line {mark.line + 1}, column {mark.column + 1}"
        parts = [p for p in (err.context, err.problem) if p] or ["invalid YAML"]
        problem = " ".join(", ".join(parts).split())
        raise ConfigError(f"{path}: malformed YAML ({problem}{where})") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: malformed YAML ({str(err).splitlines()[0]})") from None
    except RecursionError:
        raise ConfigError(f"{path}: malformed YAML (nested too deeply)") from None
    except ValueError as err:  # e.g. an integer of more digits than Python converts
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{path}: malformed YAML ({' '.join(str(err).split())})") from None
    finally:
        if loader is not None:
            loader.dispose()


def _check_nodes(loader: yaml.SafeLoader, root: yaml.Node, source: str) -> None:
    """Raise ConfigError unless the composed document ``root`` is plain data (see read_yaml)."""
    sizes: dict[int, int] = {}  # id(node) -> nodes below it, aliases expanded
    # iterative post-order walk: (node, field path, depth, children done)
    stack: list[tuple[yaml.Node, str, int, bool]] = [(root, "", 0, False)]
    while stack:
        node, at, depth, done = stack.pop()
        if done:
            kids = _children(node)
            sizes[id(node)] = 1 + sum(sizes[id(k)] for k in kids)
            if sizes[id(node)] > MAX_YAML_NODES:
                raise ConfigError(
                    f"{source}: more than {MAX_YAML_NODES} YAML nodes with aliases expanded "
                    "(an alias bomb?)"
                )
            continue
        if id(node) in sizes:  # an alias of a node already checked
            continue
        line = f"line {node.start_mark.line + 1}"
        field = at.lstrip(".") or "top level"
        if len(field) > 60:
            field = f"{field[:40]}…{field[-20:]}"
        merge_key = node.tag == _MERGE and node.value == "<<"
        if node.tag not in _PLAIN_TAGS and not merge_key:
            raise ConfigError(f"{source}: {field}: tag {node.tag!r} is not allowed ({line})")
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{source}: nested more than {MAX_YAML_DEPTH} deep ({line})")
        if isinstance(node, yaml.ScalarNode):
            _check_scalar(loader, node, source, field, line)
            sizes[id(node)] = 1
            continue
        stack.append((node, at, depth, True))
        if isinstance(node, yaml.MappingNode):
            seen: set[str] = set()
            for key, value in node.value:
                name = str(key.value) if isinstance(key, yaml.ScalarNode) else "?"
                if isinstance(key, yaml.ScalarNode) and key.tag != _MERGE:
                    if name in seen:
                        raise ConfigError(
                            f"{source}: {field}: duplicate key {name!r} "
                            f"(line {key.start_mark.line + 1})"
                        )
                    seen.add(name)
                stack.append((key, f"{at}.<key {name}>", depth + 1, False))
                stack.append((value, f"{at}.{name}", depth + 1, False))
        else:
            for k, item in enumerate(node.value):
                stack.append((item, f"{at}[{k}]", depth + 1, False))


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_scalar(
    loader: yaml.SafeLoader, node: yaml.ScalarNode, source: str, field: str, line: str
) -> None:
    """Numbers must convert and be finite."""
    if node.tag == _TAG + "float":
        value = loader.construct_yaml_float(node)
        if not math.isfinite(value):
            raise ConfigError(
                f"{source}: {field}: expected a finite number, got {node.value} ({line})"
            )
    elif node.tag == _TAG + "int":
        try:
            loader.construct_yaml_int(node)
        except ValueError:
            raise ConfigError(
                f"{source}: {field}: integer of {len(node.value)} characters is too long ({line})"
            ) from None
