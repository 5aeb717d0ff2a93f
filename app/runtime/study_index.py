"""The storage layout of a study: one folder per study, one embedded SQLite index in it.

``<runs>/<study>/study.sqlite`` holds the table ``trials`` (one row per trial, live or
simulated, written by the study runner and by the runtime's recorder alike: one index,
no second database), the table ``events`` (supervisor and runtime events of live
trials) and ``meta`` (the study's config and whether it is simulated). Each trial's
traces lie beside it in ``<runs>/<study>/trials/<id:06d>/`` (``trace_dir``, relative to
the study folder).

``trials`` columns (``complete`` is 1 only once a trial's result and traces are stored
whole; a trial that was running when its process died stays 0):

- identity: ``id, study, participant, task, assistance ('none'|'guidance'|'boundary'),
  intent_adjusted (0/1, 0 without assistance), trial_index, parameter_set`` ('' except
  in boundary-parameter sweeps), ``position`` (place in the participant's order);
- scene: ``seed`` (0 <= seed < 2**31), ``population_member`` (the simulated operator),
  ``bottom_radius_m, height_m, wall_angle_deg`` (the task's initial boundary);
- result: ``success (0/1), outcome ('success'|'failure'|'aborted'), time_s, attempts,
  failure_reason``; ``simulated (0/1), started_at, finished_at`` (ISO 8601 UTC),
  ``sim_time_s, wall_s``;
- recording loss, per stream (haptic, gaze, robot, scene): ``<stream>_rows_missing``
  and ``<stream>_seconds_missing`` (NULL: not measured); ``recorded`` (1: traces were
  written, 0: the trial ran while the recorder was dead, NULL: not said) and
  ``recording_error`` (what was lost and why, NULL when nothing); a trial missing any
  row is never ``complete``;
- the live recorder's: ``trial_number, started_t_s, closed_t_s, info`` (JSON).
"""

from __future__ import annotations

import json
import re
import sqlite3
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

INDEX_FILE = "study.sqlite"
TRACES_DIR = "trials"
LOSS_STREAMS = ("haptic", "gaze", "robot", "scene")
OUTCOMES = ("success", "failure", "aborted")
SCHEMA_VERSION = "1"

_LOSS_COLUMNS = "".join(
    f"    {s}_rows_missing INTEGER, {s}_seconds_missing REAL,\n" for s in LOSS_STREAMS
)
SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    study TEXT NOT NULL,
    participant TEXT NOT NULL,
    task TEXT NOT NULL CHECK (task IN ('cutting', 'grasping')),
    assistance TEXT NOT NULL CHECK (assistance IN ('none', 'guidance', 'boundary')),
    intent_adjusted INTEGER NOT NULL CHECK (intent_adjusted IN (0, 1)),
    trial_index INTEGER NOT NULL,
    parameter_set TEXT NOT NULL DEFAULT '',
    position INTEGER,
    seed INTEGER CHECK (seed IS NULL OR (seed >= 0 AND seed < 2147483648)),
    population_member INTEGER,
    bottom_radius_m REAL, height_m REAL, wall_angle_deg REAL,
    success INTEGER CHECK (success IS NULL OR success IN (0, 1)),
    outcome TEXT CHECK (outcome IS NULL OR outcome IN ('success', 'failure', 'aborted')),
    time_s REAL,
    attempts INTEGER,
    failure_reason TEXT,
    simulated INTEGER NOT NULL CHECK (simulated IN (0, 1)),
    started_at TEXT,
    finished_at TEXT,
    complete INTEGER NOT NULL DEFAULT 0 CHECK (complete IN (0, 1)),
    sim_time_s REAL,
    wall_s REAL,
    trace_dir TEXT,
{_LOSS_COLUMNS}    recorded INTEGER CHECK (recorded IS NULL OR recorded IN (0, 1)),
    recording_error TEXT,
    trial_number INTEGER, started_t_s REAL, closed_t_s REAL, info TEXT,
    CHECK (assistance <> 'none' OR intent_adjusted = 0)
);
CREATE UNIQUE INDEX IF NOT EXISTS trials_key ON trials
    (study, participant, task, assistance, intent_adjusted, trial_index, parameter_set)
    WHERE position IS NOT NULL;
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY AUTOINCREMENT, trial_id INTEGER REFERENCES trials(id),
    t_s REAL, unix_s REAL, kind TEXT, who TEXT, detail TEXT);
"""
# columns added after the first layout: (name -> declaration) for older index files
ADDED_COLUMNS = {
    **{f"{s}_rows_missing": "INTEGER" for s in LOSS_STREAMS},
    **{f"{s}_seconds_missing": "REAL" for s in LOSS_STREAMS},
    "recorded": "INTEGER",
    "recording_error": "TEXT",
}
KEY_COLUMNS = (
    "participant",
    "task",
    "assistance",
    "intent_adjusted",
    "trial_index",
    "parameter_set",
)


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


def check_study_name(name: str) -> str:
    """``name`` if it can name a study folder (letters, digits, '_', '-', '.'; at most
    64; not starting with '.' or '-'), else ValueError."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"study name {name!r}: letters, digits, '_', '-', '.' only, at most 64 "
            "characters, starting with a letter or digit (it names a folder)"
        )
    return name


def utc_now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def study_dir(runs_dir: str | Path, study: str) -> Path:
    return Path(runs_dir) / study


def trace_dir_name(trial_id: int) -> str:
    return f"{TRACES_DIR}/{trial_id:06d}"


class StudyIndex:
    """``study.sqlite`` of one study folder (created on first use). One connection per
    process; SQLite's WAL journal lets the recorder and a runner write side by side."""

    def __init__(self, folder: str | Path, *, study: str | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.study = study if study is not None else self.folder.name
        self.path = self.folder / INDEX_FILE
        self.db = sqlite3.connect(str(self.path), timeout=30.0, check_same_thread=False)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.executescript(SCHEMA)
        self._add_missing_columns()
        self.db.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
            (SCHEMA_VERSION,),
        )
        self.db.execute("INSERT OR IGNORE INTO meta(key, value) VALUES ('study', ?)", (self.study,))
        self.db.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('created_at', ?)", (utc_now_iso(),)
        )
        self.db.commit()

    def _add_missing_columns(self) -> None:
        """An index made by an older version gets the columns added since (NULL)."""
        have = {r[1] for r in self.db.execute("PRAGMA table_info(trials)")}
        for name, decl in ADDED_COLUMNS.items():
            if name not in have:
                self.db.execute(f"ALTER TABLE trials ADD COLUMN {name} {decl}")

    # ---- meta ---------------------------------------------------------------------------
    def set_meta(self, key: str, value: Any) -> None:
        self.db.execute(
            "INSERT INTO meta(key, value) VALUES (?, ?) "
            "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
            (key, json.dumps(value)),
        )
        self.db.commit()

    def meta(self, key: str, default: Any = None) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            return default
        try:
            return json.loads(row[0])
        except json.JSONDecodeError:
            return row[0]

    # ---- trials -------------------------------------------------------------------------
    def insert_trial(self, **columns: Any) -> int:
        """Insert one trial row (``study`` defaults to this study's name); its id."""
        columns.setdefault("study", self.study)
        names = ", ".join(columns)
        marks = ", ".join("?" for _ in columns)
        cur = self.db.execute(
            f"INSERT INTO trials({names}) VALUES ({marks})", tuple(columns.values())
        )
        self.db.commit()
        return int(cur.lastrowid)

    def update_trial(self, trial_id: int, **columns: Any) -> None:
        if not columns:
            return
        sets = ", ".join(f"{k} = ?" for k in columns)
        self.db.execute(
            f"UPDATE trials SET {sets} WHERE id = ?", (*columns.values(), int(trial_id))
        )
        self.db.commit()

    def find_trial(self, **key: Any) -> dict | None:
        """The planned trial (one with a ``position``) with these key columns, if any."""
        where = " AND ".join(f"{k} = ?" for k in key)
        rows = self._rows(
            f"SELECT * FROM trials WHERE position IS NOT NULL AND {where}", tuple(key.values())
        )
        return rows[0] if rows else None

    def trials(self, where: str = "", params: tuple = ()) -> list[dict]:
        sql = "SELECT * FROM trials" + (f" WHERE {where}" if where else "") + " ORDER BY id"
        return self._rows(sql, params)

    def trial(self, trial_id: int) -> dict | None:
        rows = self._rows("SELECT * FROM trials WHERE id = ?", (int(trial_id),))
        return rows[0] if rows else None

    def events(self) -> list[dict]:
        return self._rows("SELECT * FROM events ORDER BY id", ())

    def add_event(self, trial_id: int | None, t_s: float, kind: str, who: str, detail: str):
        self.db.execute(
            "INSERT INTO events(trial_id, t_s, unix_s, kind, who, detail) VALUES (?,?,?,?,?,?)",
            (trial_id, t_s, time.time(), kind, who, detail),
        )
        self.db.commit()

    def _rows(self, sql: str, params: tuple) -> list[dict]:
        cur = self.db.execute(sql, params)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r, strict=True)) for r in cur.fetchall()]

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> StudyIndex:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
