"""The one input reader (mjswarm.errors.read_yaml): plain YAML passes, everything else is one
ConfigError naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjswarm.errors import MAX_INPUT_BYTES, MAX_YAML_DEPTH, ConfigError, read_yaml
from mjswarm.scenario import SCENARIO_DIR


def write(tmp_path: Path, data: str | bytes, name: str = "f.yaml") -> Path:
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def test_every_shipped_yaml_file_reads() -> None:
    root = SCENARIO_DIR.parent
    files = [
        *SCENARIO_DIR.glob("*.yaml"),
        *root.glob("models/*.yaml"),
        *root.glob("tuning/**/*.yaml"),
    ]
    assert len(files) >= 8
    for path in files:
        assert isinstance(read_yaml(path, "input"), dict), path


def test_plain_yaml_features_are_kept(tmp_path: Path) -> None:
    text = (
        "\ufeffbase: &theta {m: 3, T: 1.0}\n"
        "a: *theta\n"
        "b: {<<: *theta, delta_opt: 0.05}\n"
        "when: 2024-01-01\n"
        "flags: [yes, no, null, ~]\n"
        "hex: 0x1F\n"
    )
    data = read_yaml(write(tmp_path, text), "test")
    assert data["a"] == {"m": 3, "T": 1.0}
    assert data["b"] == {"m": 3, "T": 1.0, "delta_opt": 0.05}
    assert data["when"] == "2024-01-01"  # a string, not a datetime.date
    assert data["flags"] == [True, False, None, None] and data["hex"] == 31


def test_limits_are_inclusive(tmp_path: Path) -> None:
    at_size = b"a: 1\n" + b"#" * (MAX_INPUT_BYTES - 6) + b"\n"
    assert read_yaml(write(tmp_path, at_size), "test") == {"a": 1}
    with pytest.raises(ConfigError, match="larger than"):
        read_yaml(write(tmp_path, at_size + b"#"), "test")
    deep = "a: " + "[" * MAX_YAML_DEPTH + "]" * MAX_YAML_DEPTH + "\n"
    assert read_yaml(write(tmp_path, deep), "test")["a"] is not None
    deeper = "a: " + "[" * (MAX_YAML_DEPTH + 1) + "]" * (MAX_YAML_DEPTH + 1) + "\n"
    with pytest.raises(ConfigError, match="nested more than"):
        read_yaml(write(tmp_path, deeper), "test")


def test_shared_aliases_count_once_per_use(tmp_path: Path) -> None:
    fan = "x: &x [" + ", ".join(["1"] * 400) + "]\n" + "y: [" + ", ".join(["*x"] * 400) + "]\n"
    with pytest.raises(ConfigError, match="alias"):  # 400 × 400 expanded nodes > the limit
        read_yaml(write(tmp_path, fan), "test")
    few = "x: &x [1, 2]\n" + "y: [" + ", ".join(["*x"] * 300) + "]\n"
    assert len(read_yaml(write(tmp_path, few), "test")["y"]) == 300


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b"a: 1\n\x00", "binary"),
        ("a: 'caf\xe9'\n".encode("latin-1"), "not UTF-8 text (byte 7: 0xe9)"),
        (b"", "empty"),
        (b"   \n\n", "empty"),
        (b"a: !!set {x}\n", "tag"),
        (b"a: !!python/name:os.system\n", "python/name"),
        (b"a: &a [*a]\n", "nested more than"),
        (b"a: {b: 1, b: 2}\n", "a: duplicate key 'b'"),
        (b"a: [1, .NaN]\n", "a[1]: expected a finite number"),
        (b"a: -.Inf\n", "a: expected a finite number"),
        (b"a: " + b"1" * 5000 + b"\n", "too long"),
        (b"a: \x07\n", "malformed YAML"),
    ],
)
def test_bad_content_is_one_config_error_naming_the_file(
    tmp_path: Path, data: bytes, needle: str
) -> None:
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        read_yaml(path, "test")
    message = str(info.value)
    assert message.startswith(f"{path}: ") and needle in message and "\n" not in message
