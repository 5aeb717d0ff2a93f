"""The intent model workflow's endpoints: save a collection run from the collection page
(``web/collect.html``), see and replace the active intent model.

- ``GET /api/intent/collection``: the collection page's gaze source (rate, tracker name).
- ``POST /api/intent/recordings``: one collection run -> ``REC.csv`` + ``REC.json`` in the
  collection folder (both or neither); answers the file names and the labelling warnings.
- ``GET /api/intent/model``: the active model (name, synthetic, rate, unit, CV AUC), as
  the core reports it in its snapshot.
- ``PUT /api/intent/model``: a model file (JSON body). Validated here (422 naming the
  field; 409 on a rate or unit the gaze stream does not have), then handed to the core as
  a :class:`~app.runtime.api.SetIntentModel` command, which swaps it at a tick boundary.

Saving a collection run (and the server-side capture) needs the operator's or the
supervisor's token (the collection page is the participant's screen); replacing the model
needs the supervisor's.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, HTTPException, Query, Request
from pydantic import BaseModel, ConfigDict, Field

from app.controller.intent_model import ScreenGeometryRecord
from app.intent.capture import CaptureError, GazeCapture
from app.intent.dataset import labelling_warnings
from app.intent.recording import (
    RecordingError,
    RecordingSidecar,
    press_rows,
    read_recording,
    write_recording,
)
from app.runtime.api import SetIntentModel, intent_model_info
from app.server.auth import Operator, State, Supervisor
from app.server.errors import command
from app.server.intent_models import MAX_MODEL_BYTES, ModelRefused, check_model_for_runtime

router = APIRouter(prefix="/api/intent", tags=["intent"])

MAX_SAMPLES = 500_000  # ~2.3 h at 60 Hz
# a whole run's JSON (t, x, y, valid per sample, ~70 bytes each at most) -- the one body
# bigger than the API's 64 KiB default; only the supervisor's is ever read
MAX_RECORDING_BODY_BYTES = 48 * 1024 * 1024
MAX_MODEL_BODY_BYTES = MAX_MODEL_BYTES
_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class CollectionSettings:
    """Where collection runs go and where the gaze comes from: ``gaze_source`` is
    'browser' (the page's mouse, on the page's clock: the demo's gaze source) or
    'server' (``gaze_source_factory`` builds the configured tracker; the server records
    it and stamps the page's presses on the tracker's clock, :mod:`app.intent.capture`)."""

    directory: Path = Path("recordings") / "intent"
    gaze_source: Literal["browser", "server"] = "browser"
    tracker: str = "browser mouse (demo gaze source)"
    rate_hz: float = 60.0
    # builds a GazeSource (app.devices.base); the composition root passes it in
    gaze_source_factory: Callable[[], Any] | None = None


def collection_settings(request: Request) -> CollectionSettings:
    """The app's settings (``app.state.intent_collection``), else the defaults."""
    settings = getattr(request.app.state, "intent_collection", None)
    return settings if isinstance(settings, CollectionSettings) else CollectionSettings()


class CollectionRun(BaseModel):
    """One run of the collection page: samples on the tracker's clock and press times
    on the same clock; ``x_px``/``y_px`` are null where ``valid`` is false."""

    model_config = ConfigDict(extra="forbid")

    participant: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")
    tracker: str = Field(min_length=1, max_length=200)
    rate_hz: float = Field(gt=0, le=2000)
    screen: ScreenGeometryRecord
    notes: str = Field("", max_length=2000)
    t_s: list[float] = Field(min_length=1, max_length=MAX_SAMPLES)
    x_px: list[float | None] = Field(max_length=MAX_SAMPLES)
    y_px: list[float | None] = Field(max_length=MAX_SAMPLES)
    valid: list[bool] = Field(max_length=MAX_SAMPLES)
    presses_t_s: list[float] = Field(max_length=10_000)


@router.get("/collection")
def collection_source(request: Request) -> dict:
    """The gaze source the collection page records from."""
    s = collection_settings(request)
    return {
        "gaze_source": s.gaze_source,
        "tracker": s.tracker,
        "rate_hz": s.rate_hz,
    }


def _save_run(
    s: CollectionSettings,
    *,
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    valid: np.ndarray,
    presses_t_s: np.ndarray,
    participant: str,
    tracker: str,
    rate_hz: float,
    screen: ScreenGeometryRecord,
    notes: str,
    who: str,
) -> dict:
    """Write one run as CSV + sidecar; 422 naming the problem, nothing written."""
    if len(t) < 2:
        raise HTTPException(422, "a collection run needs samples: got fewer than 2")
    valid = valid & np.isfinite(x) & np.isfinite(y)
    press, warnings = press_rows(t, presses_t_s)
    now = dt.datetime.now(dt.UTC)
    sidecar = RecordingSidecar(
        tracker=tracker,
        rate_hz=rate_hz,
        clock="tracker",
        screen=screen,
        participant=participant,
        date=now.strftime("%Y-%m-%dT%H:%M:%SZ"),
        synthetic=False,
        notes=notes,
    )
    name = f"{_SAFE.sub('_', participant)}_{now.strftime('%Y%m%dT%H%M%S_%fZ')}"
    path = s.directory / f"{name}.csv"
    try:
        write_recording(path, t_s=t, x_px=x, y_px=y, valid=valid, press=press, sidecar=sidecar)
    except RecordingError as exc:
        raise HTTPException(422, str(exc)) from None
    try:
        warnings += labelling_warnings(read_recording(path))
    except RecordingError as exc:  # e.g. no presses: saved, but it cannot train
        warnings.append(str(exc))
    return {
        "csv": str(path),
        "sidecar": str(path.with_suffix(".json")),
        "n_samples": int(len(t)),
        "n_presses": int(press.sum()),
        "warnings": warnings,
        "saved_by": who,
    }


@router.post("/recordings", status_code=201, max_body_size=MAX_RECORDING_BODY_BYTES)
def save_recording(body: CollectionRun, request: Request, who: Operator) -> dict:
    """Save a run the page recorded itself (gaze source 'browser')."""
    n = len(body.t_s)
    if not (len(body.x_px) == len(body.y_px) == len(body.valid) == n):
        raise HTTPException(422, f"t_s, x_px, y_px and valid must be equally long (t_s: {n})")
    nan = float("nan")
    return _save_run(
        collection_settings(request),
        t=np.asarray(body.t_s, float),
        x=np.array([nan if v is None else v for v in body.x_px], float),
        y=np.array([nan if v is None else v for v in body.y_px], float),
        valid=np.asarray(body.valid, bool),
        presses_t_s=np.asarray(body.presses_t_s, float),
        participant=body.participant,
        tracker=body.tracker,
        rate_hz=body.rate_hz,
        screen=body.screen,
        notes=body.notes,
        who=who,
    )


class CaptureStart(BaseModel):
    """Start a server-side capture (gaze source 'server')."""

    model_config = ConfigDict(extra="forbid")

    participant: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.\-]+$")
    screen: ScreenGeometryRecord
    notes: str = Field("", max_length=2000)


@dataclass
class _ActiveCapture:
    capture: GazeCapture
    meta: CaptureStart


def _active(request: Request) -> _ActiveCapture:
    active = getattr(request.app.state, "intent_capture", None)
    if not isinstance(active, _ActiveCapture):
        raise HTTPException(409, "no capture running: POST /api/intent/collection/start first")
    return active


@router.post("/collection/start", status_code=201)
def capture_start(body: CaptureStart, request: Request, who: Operator) -> dict:
    s = collection_settings(request)
    if s.gaze_source != "server" or s.gaze_source_factory is None:
        raise HTTPException(409, "the gaze source is the browser: the page records the gaze")
    if isinstance(getattr(request.app.state, "intent_capture", None), _ActiveCapture):
        raise HTTPException(409, "a capture is already running: stop it first")
    capture = GazeCapture(s.gaze_source_factory())
    try:
        capture.start()
    except Exception as exc:  # noqa: BLE001 - a tracker that will not connect, named
        raise HTTPException(503, f"the gaze source did not start: {exc!r}") from None
    request.app.state.intent_capture = _ActiveCapture(capture, body)
    return {"started": True, "rate_hz": capture.rate_hz, "started_by": who}


@router.post("/collection/press")
def capture_press(request: Request, who: Operator) -> dict:
    try:
        return {"t_s": _active(request).capture.press()}
    except CaptureError as exc:
        raise HTTPException(409, str(exc)) from None


@router.post("/collection/stop", status_code=201)
def capture_stop(request: Request, who: Operator) -> dict:
    active = _active(request)
    request.app.state.intent_capture = None
    t, x, y, valid, presses = active.capture.stop()
    s = collection_settings(request)
    out = _save_run(
        s, t=t, x=x, y=y, valid=valid, presses_t_s=presses, participant=active.meta.participant,
        tracker=s.tracker, rate_hz=active.capture.rate_hz, screen=active.meta.screen,
        notes=active.meta.notes, who=who,
    )  # fmt: skip
    if active.capture.truncated:
        out["warnings"].append("the capture reached its sample limit and stopped early")
    if active.capture.error:
        out["warnings"].append(active.capture.error)
    return out


@router.get("/model")
def active_model(state: State) -> dict:
    """The active intent model, as the core reports it."""
    return intent_model_info(state.runtime.snapshot())


@router.put("/model", max_body_size=MAX_MODEL_BODY_BYTES)
async def load_model(
    request: Request,
    state: State,
    who: Supervisor,
    name: Annotated[str, Query(max_length=200)] = "uploaded model",
    resample: Annotated[bool, Query()] = False,
) -> dict:
    """Make a model file the active intent model (JSON body: the file's content)."""
    raw = await request.body()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise HTTPException(422, f"the model file is not UTF-8 text (byte {exc.start})") from None
    before = intent_model_info(state.runtime.snapshot())
    try:
        check_model_for_runtime(raw, before, resample=resample)
    except ModelRefused as exc:
        raise HTTPException(exc.status, str(exc)) from None
    state.runtime.submit(command(SetIntentModel, model_json=text, name=name, who=who))
    for _ in range(100):  # the core swaps it at its next tick; wait for the snapshot to say so
        info = intent_model_info(state.runtime.snapshot())
        if info.get("generation", 0) != before.get("generation", 0):
            if info.get("error"):
                raise HTTPException(409, f"the core refused the model: {info['error']}")
            return {"loaded": True, **info}
        await asyncio.sleep(0.02)
    raise HTTPException(504, "the core did not confirm the model within 2 s")
