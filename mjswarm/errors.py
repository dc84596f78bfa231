"""Bad user input: the one exception type for it, and the YAML file reader that raises it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """Invalid configuration; the message names the source, the field and what was expected.

    CLIs catch it, print its message on one line and exit with status 2.
    """


def read_yaml(path: str | Path, kind: str) -> Any:
    """Parse the YAML file ``path`` (a ``kind`` file, e.g. "scenario") with ``yaml.safe_load``.

    Raises:
        ConfigError: the file cannot be read or is not valid YAML, naming the file.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read {kind} file ({err.strerror})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: malformed YAML ({str(err).splitlines()[0]})") from None
