"""Field validators: each failure is one ConfigError line naming the field and what was expected."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mjswarm.errors import ConfigError


def is_number(value: Any) -> bool:
    """True for an int or float that is not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def positive(value: Any) -> bool:
    """True for a finite number > 0."""
    return is_number(value) and math.isfinite(value) and value > 0


def non_negative(value: Any) -> bool:
    """True for a finite number ≥ 0."""
    return is_number(value) and math.isfinite(value) and value >= 0


def int_at_least(value: Any, lo: int) -> bool:
    """True for an int (not a bool) ≥ ``lo``."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= lo


def short(value: Any, limit: int = 60) -> str:
    """One-line repr of a value for error messages."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def require(ok: bool, where: str, expected: str, value: Any) -> None:
    """Raise ``ConfigError("{where}: expected {expected}, got {value}")`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"{where}: expected {expected}, got {short(value)}")


def check_keys(raw: Any, where: str, allowed: Sequence[str], required: Sequence[str] = ()) -> None:
    """ConfigError unless ``raw`` is a mapping with only ``allowed`` and all ``required`` keys."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping, got {short(raw)}")
    unknown = sorted(str(k) for k in raw if k not in allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {unknown}; expected some of {list(allowed)}")
    missing = [k for k in required if k not in raw]
    if missing:
        raise ConfigError(f"{where}: missing field(s) {missing}")
