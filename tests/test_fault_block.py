"""The ``faults:`` block and play's flags: good entries read back, bad ones are one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from test_play import play

from mjswarm.errors import ConfigError
from mjswarm.scenario import load_scenario, parse_scenario, write_scenario
from mjswarm.scenario.faults import Fault, FaultKind, SensorMode

TWO = {
    "drones": [
        {"start": [-4, 0, 1.5], "goal": [4, 0, 1.5]},
        {"start": [0, -4, 1.5], "goal": [0, 4, 1.5]},
    ]
}
GOOD = [
    {"drone": 1, "kind": "silent", "at": 1.0},
    {"drone": 0, "kind": "rotor", "at": 1.5, "rotor": 2, "k": 0.0},
]


def scenario_with(faults: object) -> dict:
    return {**TWO, "faults": faults}


def test_a_faults_block_reads_into_typed_entries_and_writes_back(tmp_path: Path) -> None:
    sc = parse_scenario(scenario_with(GOOD), "good.yaml")
    assert sc.faults == (
        Fault(drone=1, kind=FaultKind.SILENT, at=1.0),
        Fault(drone=0, kind=FaultKind.ROTOR, at=1.5, rotor=2, k=0.0),
    )
    path = tmp_path / "s.yaml"
    write_scenario(path, sc)
    assert load_scenario(path).faults == sc.faults


def test_sensor_entries_take_a_mode_an_offset_and_a_duration() -> None:
    entries = [
        {"drone": 0, "kind": "sensor", "at": 0.5, "mode": "offset", "offset": [0.1, 0, 0],
         "duration": 2},
        {"drone": 1, "kind": "sensor", "at": 0.5, "mode": "dropout", "duration": 1.0},
    ]  # fmt: skip
    offset, dropout = parse_scenario(scenario_with(entries), "s.yaml").faults
    assert offset.mode == SensorMode.OFFSET and offset.offset == (0.1, 0.0, 0.0)
    assert offset.until == 2.5
    assert dropout.mode == SensorMode.DROPOUT and dropout.offset is None


@pytest.mark.parametrize(
    ("entry", "needle"),
    [
        ({"drone": 0, "kind": "melted", "at": 1.0}, "faults[0].kind"),
        ({"drone": 2, "kind": "silent", "at": 1.0}, "faults[0].drone"),
        ({"drone": -1, "kind": "silent", "at": 1.0}, "faults[0].drone"),
        ({"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 0, "k": 1.5}, "faults[0].k"),
        ({"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 0, "k": -0.1}, "faults[0].k"),
        ({"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 4, "k": 0.5}, "faults[0].rotor"),
        ({"drone": 0, "kind": "silent", "at": -1.0}, "faults[0].at"),
        ({"drone": 0, "kind": "silent", "at": 1.0, "colour": "red"}, "colour"),
        ({"drone": 0, "kind": "frozen", "at": 1.0, "k": 0.5}, "'k'"),
        ({"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 1}, "['k']"),
        ({"drone": 0, "kind": "silent"}, "['at']"),
        ({"kind": "silent", "at": 1.0}, "['drone']"),
        ({"drone": 0, "kind": "sensor", "at": 1.0, "mode": "offset", "duration": 1},
         "faults[0].offset"),
        ({"drone": 0, "kind": "sensor", "at": 1.0, "mode": "dropout", "duration": 0},
         "faults[0].duration"),
        ({"drone": 0, "kind": "silent", "at": 1.0, "duration": -2}, "faults[0].duration"),
    ],
)  # fmt: skip
def test_bad_entries_are_one_line_errors_naming_the_field(entry: dict, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_scenario(scenario_with([entry]), "bad.yaml")
    message = str(info.value)
    assert "\n" not in message and message.startswith("bad.yaml: faults"), message
    assert needle in message, message


@pytest.mark.parametrize(
    ("faults", "needle"),
    [
        ({"drone": 0, "kind": "silent", "at": 1.0}, "a list of fault entries"),
        ([GOOD[0], {"drone": 1, "kind": "frozen", "at": 2.0}], "one fault per drone"),
    ],
)
def test_bad_blocks_are_one_line_errors(faults: object, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle) as info:
        parse_scenario(scenario_with(faults), "bad.yaml")
    assert "\n" not in str(info.value)




@pytest.mark.parametrize(
    ("how", "needle"),
    [
        ("file", "faults[0].k"),
        ("flag", "--fault[0].kind"),
        ("flag_yaml", "--fault"),
        ("flag_drone", "--fault[0].drone"),
        ("random", "--random-fault"),
    ],
)
def test_the_play_command_exits_2_with_one_line_on_a_bad_fault(
    tmp_path: Path, how: str, needle: str
) -> None:
    path = tmp_path / "s.yaml"
    bad = [{"drone": 0, "kind": "rotor", "at": 1.0, "rotor": 0, "k": 2.0}]
    path.write_text(yaml.safe_dump(scenario_with(bad) if how == "file" else TWO))
    extra = {
        "file": [],
        "flag": ["--fault", "{drone: 0, kind: melted, at: 1.0}"],
        "flag_yaml": ["--fault", "{drone: 0, kind: [silent"],
        "flag_drone": ["--fault", "{drone: 5, kind: frozen, at: 1.0}"],
        "random": ["--random-fault", "-3"],
    }[how]
    out = play(str(path), "--no-record", *extra)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_the_play_command_names_the_faults_it_flew_in_its_json(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(TWO))
    out = play(str(path), "--no-record", "--json", "--deterministic", "2",
               "--fault", "{drone: 1, kind: frozen, at: 1.0}", "--random-fault", "4")  # fmt: skip
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    flown = res["faults"]["flown"]
    assert flown[0] == {**flown[0], "drone": 1, "kind": "frozen", "at": 1.0, "struck": True}
    assert len(flown) == 2 and (flown[1]["drone"], flown[1]["kind"]) == (0, "silent")  # seed 4
