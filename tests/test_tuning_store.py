"""Study files: a study database of this schema (old or new) opens; anything else is refused before
anything is written."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from mjswarm.errors import ConfigError
from tuning.campaign.store import _SCHEMA, SCHEMA_VERSION, Study, check_storage


def test_a_new_study_file_has_the_schema_version(tmp_path: Path) -> None:
    study = Study(tmp_path / "s.db", "a", "average", {"seed": 0})
    study.close()
    check_storage(tmp_path / "s.db")
    db = sqlite3.connect(tmp_path / "s.db")
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


def test_a_study_file_written_before_versioning_still_opens(tmp_path: Path) -> None:
    db = sqlite3.connect(tmp_path / "old.db")
    db.executescript(_SCHEMA)
    db.execute("INSERT INTO studies VALUES ('a', 'average', '{\"seed\": 0}', 'x', 0.0)")
    db.commit()
    db.close()
    study = Study(tmp_path / "old.db", "a", "average", {"seed": 0})
    assert not study.created
    study.close()


def test_missing_and_empty_files_become_new_studies(tmp_path: Path) -> None:
    check_storage(tmp_path / "absent.db")
    (tmp_path / "empty.db").write_bytes(b"")
    study = Study(tmp_path / "empty.db", "a", "single", {})
    assert study.created
    study.close()


def test_refusing_a_foreign_database_leaves_it_untouched(tmp_path: Path) -> None:
    path = tmp_path / "songs.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE songs (title TEXT)")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(ConfigError, match="another program"):
        Study(path, "a", "average", {})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["songs.db"]


def test_unreadable_stored_settings_are_a_config_error(tmp_path: Path) -> None:
    Study(tmp_path / "s.db", "a", "average", {}).close()
    db = sqlite3.connect(tmp_path / "s.db")
    db.execute("UPDATE studies SET settings = 'not json' WHERE name = 'a'")
    db.commit()
    db.close()
    with pytest.raises(ConfigError, match="unreadable settings"):
        Study(tmp_path / "s.db", "a", "average", {})
