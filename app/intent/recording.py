"""Intent collection recordings: one CSV of gaze samples plus a JSON sidecar.

CSV (``REC.csv``), header ``t_s,x_px,y_px,valid,key``:

- ``t_s``: the tracker's own clock (s), strictly increasing;
- ``x_px``, ``y_px``: gaze on the collection screen (px, origin top-left, y down);
  empty (or ``nan``) when ``valid`` is 0;
- ``valid``: 1 if the eyes were tracked, else 0;
- ``key``: ``space`` on the sample row nearest a press, empty otherwise.

Sidecar (``REC.json``, :class:`RecordingSidecar`): tracker, nominal rate, screen size
in px and cm, viewing distance, participant id, date. A CSV without its sidecar still
reads, with a warning: the rate from the median sample interval, the unit px.

Writing is all or nothing: both files go to temporary names in the target folder first
and are renamed into place only when both are complete.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from app.controller.intent_model import ScreenGeometryRecord

RECORDING_FORMAT = "gazeguide.intent_recording/1"
CSV_COLUMNS = ("t_s", "x_px", "y_px", "valid", "key")
PRESS_KEY = "space"


class RecordingError(ValueError):
    """A recording is malformed (the message names the file, line and column)."""


class RecordingSidecar(BaseModel):
    """What a recording's CSV cannot say: who, with what tracker, on what screen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: Literal["gazeguide.intent_recording/1"] = RECORDING_FORMAT
    tracker: str = Field(min_length=1, description="gaze source, e.g. 'browser-mouse'")
    rate_hz: float = Field(gt=0, le=10000, description="the tracker's nominal rate")
    clock: str = Field("tracker", description="whose clock t_s is on")
    screen: ScreenGeometryRecord
    participant: str = Field(min_length=1, max_length=200)
    date: str = Field(min_length=1, description="ISO 8601, UTC")
    synthetic: bool = Field(False, description="True for simulated gaze")
    notes: str = ""


@dataclass(frozen=True, eq=False)
class Recording:
    """One collection run: samples (arrays of equal length) and what is known about it.

    ``sidecar`` is None when the CSV had none; ``rate_hz`` is then the median-interval
    estimate and ``warnings`` says so.
    """

    name: str
    t_s: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    valid: np.ndarray  # bool
    press: np.ndarray  # bool: the row nearest a press
    rate_hz: float
    sidecar: RecordingSidecar | None
    warnings: tuple[str, ...] = ()

    @property
    def participant(self) -> str | None:
        return None if self.sidecar is None else self.sidecar.participant

    @property
    def synthetic(self) -> bool:
        return self.sidecar is not None and self.sidecar.synthetic

    @property
    def press_indices(self) -> np.ndarray:
        return np.flatnonzero(self.press)


def sidecar_path(csv_path: Path) -> Path:
    return Path(csv_path).with_suffix(".json")


def check_samples(
    t_s: np.ndarray, x_px: np.ndarray, y_px: np.ndarray, valid: np.ndarray, *, source: str
) -> None:
    """Raise :class:`RecordingError` on unsorted or repeated timestamps, non-finite times
    or a valid sample without finite coordinates (rows counted from 1 after the header)."""
    if not (len(t_s) == len(x_px) == len(y_px) == len(valid)):
        raise RecordingError(f"{source}: columns have different lengths")
    if len(t_s) == 0:
        raise RecordingError(f"{source}: no samples")
    bad = np.flatnonzero(~np.isfinite(t_s))
    if bad.size:
        raise RecordingError(
            f"{source}: row {bad[0] + 1}: t_s = {float(t_s[bad[0]])} is not finite"
        )
    dt = np.diff(t_s)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = back[0] + 1
        raise RecordingError(
            f"{source}: row {i + 1}: t_s = {float(t_s[i])} is before row {i}'s "
            f"{float(t_s[i - 1])}: "
            "timestamps are unsorted"
        )
    same = np.flatnonzero(dt == 0)
    if same.size:
        i = same[0] + 1
        raise RecordingError(
            f"{source}: row {i + 1}: t_s = {float(t_s[i])} repeats row {i}'s: timestamps must "
            "strictly increase"
        )
    lost = np.flatnonzero(valid & ~(np.isfinite(x_px) & np.isfinite(y_px)))
    if lost.size:
        raise RecordingError(
            f"{source}: row {lost[0] + 1}: valid = 1 but x_px/y_px are not finite numbers"
        )


def _parse_float(text: str, *, source: str, line: int, column: str, blank_ok: bool) -> float:
    text = text.strip()
    if text == "" and blank_ok:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise RecordingError(
            f"{source}: line {line}: column {column!r}: {text!r} is not a number"
        ) from None


def read_recording(csv_path: str | Path) -> Recording:
    """Read ``REC.csv`` and its sidecar ``REC.json`` (if present)."""
    path = Path(csv_path)
    source = str(path)
    try:
        fh = open(path, newline="", encoding="utf-8-sig")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise RecordingError(f"{source}: cannot read ({exc.strerror})") from None
    t, x, y, v, k = [], [], [], [], []
    with fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise RecordingError(
                f"{source}: empty file, expected {','.join(CSV_COLUMNS)}"
            ) from None
        except csv.Error as exc:
            raise RecordingError(f"{source}: line 1: {exc}") from None
        if tuple(header) != CSV_COLUMNS:
            raise RecordingError(
                f"{source}: line 1: header must be {','.join(CSV_COLUMNS)}, got {','.join(header)}"
            )
        try:
            for row in reader:
                line = reader.line_num
                if not row:
                    continue
                if len(row) != len(CSV_COLUMNS):
                    raise RecordingError(
                        f"{source}: line {line}: expected {len(CSV_COLUMNS)} columns, "
                        f"got {len(row)}"
                    )
                valid_text = row[3].strip()
                if valid_text not in ("0", "1"):
                    raise RecordingError(
                        f"{source}: line {line}: column 'valid': expected 0 or 1, "
                        f"got {valid_text!r}"
                    )
                key = row[4].strip()
                if key not in ("", PRESS_KEY):
                    raise RecordingError(
                        f"{source}: line {line}: column 'key': expected {PRESS_KEY!r} or "
                        f"empty, got {key!r}"
                    )
                t.append(_parse_float(row[0], source=source, line=line, column="t_s",
                                      blank_ok=False))  # fmt: skip
                x.append(_parse_float(row[1], source=source, line=line, column="x_px",
                                      blank_ok=True))  # fmt: skip
                y.append(_parse_float(row[2], source=source, line=line, column="y_px",
                                      blank_ok=True))  # fmt: skip
                v.append(valid_text == "1")
                k.append(key == PRESS_KEY)
        except csv.Error as exc:
            raise RecordingError(f"{source}: line {reader.line_num}: {exc}") from None
    t_s, x_px, y_px = np.array(t, float), np.array(x, float), np.array(y, float)
    valid, press = np.array(v, bool), np.array(k, bool)
    check_samples(t_s, x_px, y_px, valid, source=source)
    warnings: list[str] = []
    side = sidecar_path(path)
    if side.exists():
        sidecar = read_sidecar(side)
        rate_hz = sidecar.rate_hz
    else:
        sidecar = None
        if len(t_s) < 2:
            raise RecordingError(f"{source}: no sidecar and fewer than 2 samples: no rate")
        rate_hz = float(1.0 / np.median(np.diff(t_s)))
        warnings.append(
            f"{source}: no sidecar {side.name}: rate taken as {rate_hz:.3f} Hz from the median "
            "sample interval, unit px, screen unknown"
        )
    return Recording(
        name=path.stem,
        t_s=t_s,
        x_px=x_px,
        y_px=y_px,
        valid=valid,
        press=press,
        rate_hz=rate_hz,
        sidecar=sidecar,
        warnings=tuple(warnings),
    )


def read_sidecar(path: Path) -> RecordingSidecar:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return RecordingSidecar.model_validate_json(text)
    except ValidationError as exc:
        errs = []
        for err in exc.errors()[:5]:
            field = ".".join(str(p) for p in err.get("loc", ())) or "<file>"
            if err.get("type") == "missing":
                errs.append(f"field '{field}' is missing")
            else:
                errs.append(f"field '{field}': {err.get('msg')}")
        raise RecordingError(f"{path}: " + "; ".join(errs)) from None


def _fmt(value: float) -> str:
    return "" if not math.isfinite(value) else repr(float(value))


def write_recording(
    csv_path: str | Path,
    *,
    t_s: np.ndarray,
    x_px: np.ndarray,
    y_px: np.ndarray,
    valid: np.ndarray,
    press: np.ndarray,
    sidecar: RecordingSidecar,
    overwrite: bool = False,
) -> Path:
    """Check and write ``REC.csv`` + ``REC.json``; both or neither appear."""
    path = Path(csv_path)
    t_s, x_px, y_px = (np.asarray(a, float) for a in (t_s, x_px, y_px))
    valid, press = np.asarray(valid, bool), np.asarray(press, bool)
    check_samples(t_s, x_px, y_px, valid, source=str(path))
    if len(press) != len(t_s):
        raise RecordingError(f"{path}: press column has {len(press)} rows, t_s {len(t_s)}")
    side = sidecar_path(path)
    if not overwrite:
        for p in (path, side):
            if p.exists():
                raise RecordingError(f"{p}: exists already (not overwritten)")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_csv = tmp_json = None
    try:
        with tempfile.NamedTemporaryFile(
            "w", dir=path.parent, prefix=f".{path.stem}.", suffix=".csv.tmp", delete=False,
            newline="", encoding="utf-8",
        ) as fh:  # fmt: skip
            tmp_csv = fh.name
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(CSV_COLUMNS)
            for i in range(len(t_s)):
                ok = bool(valid[i])
                w.writerow(
                    (
                        repr(float(t_s[i])),
                        _fmt(x_px[i]) if ok else "",
                        _fmt(y_px[i]) if ok else "",
                        "1" if ok else "0",
                        PRESS_KEY if press[i] else "",
                    )
                )
        with tempfile.NamedTemporaryFile(
            "w", dir=path.parent, prefix=f".{path.stem}.", suffix=".json.tmp", delete=False,
            encoding="utf-8",
        ) as fh:  # fmt: skip
            tmp_json = fh.name
            fh.write(sidecar.model_dump_json(indent=2) + "\n")
        os.replace(tmp_json, side)
        tmp_json = None
        try:
            os.replace(tmp_csv, path)
        except OSError:
            side.unlink(missing_ok=True)  # no sidecar without its CSV
            raise
        tmp_csv = None
    finally:
        for tmp in (tmp_csv, tmp_json):
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
    return path


def press_rows(t_s: np.ndarray, press_times_s: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """Mark the sample row nearest each press time; warnings for presses outside the
    samples or two presses on one row (the later is dropped)."""
    t_s = np.asarray(t_s, float)
    press = np.zeros(len(t_s), bool)
    warnings: list[str] = []
    for tp in np.asarray(press_times_s, float):
        if not math.isfinite(tp) or tp < t_s[0] - 0.5 or tp > t_s[-1] + 0.5:
            warnings.append(f"press at t = {tp!r} s is outside the samples: dropped")
            continue
        i = int(np.clip(np.searchsorted(t_s, tp), 1, len(t_s) - 1))
        i = i - 1 if abs(t_s[i - 1] - tp) <= abs(t_s[i] - tp) else i
        if press[i]:
            warnings.append(f"two presses nearest the sample at t = {t_s[i]:.3f} s: one kept")
        press[i] = True
    return press, warnings
