"""Trace files of a trial: one Arrow IPC stream file per stream while the trial runs
(each batch written through to the OS, so a ``kill -9`` loses no written batch), read
back whole or up to a torn last batch, converted to Parquet once the trial closed.

The streams and their schemas are :data:`STREAMS` / :data:`SCHEMAS`; the recorder
(:mod:`app.runtime.recorder`) writes them.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.ipc as ipc

from app.runtime.columns import GAZE_COLUMNS, HAPTIC_COLUMNS, ROBOT_COLUMNS
from app.runtime.study_index import study_dir

_BOOL = {"hold", "button_close", "valid", "fixating", "gripper_cmd_closed", "gripper_closed"}
_BOOL |= {"holding"}
_STR = {"mode", "kind", "who", "detail"}
_LIST = {"qpos"}
EVENT_COLUMNS = ("t_s", "kind", "who", "detail")
SCENE_COLUMNS = ("t_s", "qpos")  # the simulation's joint state (arm, ball, strip), ~30 Hz
STREAMS: dict[str, tuple[str, ...]] = {
    "haptic": HAPTIC_COLUMNS,
    "gaze": GAZE_COLUMNS,
    "robot": ROBOT_COLUMNS,
    "scene": SCENE_COLUMNS,
    "events": EVENT_COLUMNS,
}


def _schema(columns: tuple[str, ...]) -> pa.Schema:
    def typ(c: str) -> pa.DataType:
        if c in _BOOL:
            return pa.bool_()
        if c in _STR:
            return pa.string()
        if c in _LIST:
            return pa.list_(pa.float64())
        return pa.float64()

    return pa.schema([(c, typ(c)) for c in columns])


SCHEMAS = {k: _schema(v) for k, v in STREAMS.items()}


def warm_up() -> None:
    """Make pyarrow's first conversion now: it imports pandas on first use (0.3 s here,
    more under load), which would otherwise stall the first batch of the first trial."""
    pa.array([0.0], type=pa.float64())


class TraceStream:
    """One stream file of an open trial; ``write`` appends one record batch."""

    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = path
        self.schema = schema
        self.file = pa.OSFile(str(path), "wb")  # unbuffered: each batch reaches the OS
        self.writer = ipc.new_stream(self.file, schema)

    def write(self, rows: list[tuple]) -> None:
        cols = list(zip(*rows, strict=True))
        arrays = [pa.array(c, type=f.type) for c, f in zip(cols, self.schema, strict=True)]
        self.writer.write_batch(pa.record_batch(arrays, schema=self.schema))

    def close(self) -> None:
        self.writer.close()
        self.file.close()


def read_stream(path: str | Path) -> pa.Table:
    """Every complete batch of an Arrow IPC stream file, also one cut off by a crash."""
    batches = []
    schema = None
    with pa.memory_map(str(path), "r") as src:
        try:
            reader = ipc.open_stream(src)
        except pa.ArrowInvalid:
            return pa.table({})
        schema = reader.schema
        while True:
            try:
                batches.append(reader.read_next_batch())
            except StopIteration:
                break
            except (pa.ArrowInvalid, OSError):  # torn tail after kill -9
                break
    return pa.Table.from_batches(batches, schema=schema)


def read_trial(trial_dir: str | Path) -> dict[str, Any]:
    """pandas DataFrames of a trial's streams (from Parquet if converted)."""
    d = Path(trial_dir)
    out = {}
    for k in STREAMS:
        pq_path, st_path = d / f"{k}.parquet", d / f"{k}.arrows"
        if pq_path.exists():
            import pyarrow.parquet as pq

            out[k] = pq.read_table(pq_path).to_pandas()
        elif st_path.exists():
            out[k] = read_stream(st_path).to_pandas()
    return out


def to_parquet(trial_dir: str | Path) -> list[Path]:
    """Convert a closed trial's Arrow streams to Parquet, each replacing its stream: a
    stream is kept once (the Parquet file is complete on disk before the stream goes)."""
    import pyarrow.parquet as pq

    d = Path(trial_dir)
    out = []
    for k in STREAMS:
        src = d / f"{k}.arrows"
        if src.exists():
            dst = d / f"{k}.parquet"
            part = d / f"{k}.parquet.part"
            pq.write_table(read_stream(src), part)
            part.replace(dst)
            src.unlink()
            out.append(dst)
    return out


def last_trial_number(root: str | Path, study: str) -> int:
    """The highest trial number recorded for ``study`` in the runs folder ``root`` (0 if
    none); reads the study's index without creating it (no file appears where nothing
    was recorded)."""
    path = study_dir(root, study) / "study.sqlite"
    if not path.exists():
        return 0
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5.0)
    try:
        row = db.execute("SELECT MAX(trial_number) FROM trials").fetchone()
    except sqlite3.OperationalError:  # an index without the trials table yet
        return 0
    finally:
        db.close()
    return int(row[0] or 0)
