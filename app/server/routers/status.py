"""Read-only state: ``GET /api/status`` (the latest snapshot) and ``GET /api/camera.jpg``."""

from __future__ import annotations

import json

import numpy as np
from fastapi import APIRouter, HTTPException
from fastapi.responses import Response

from app.server.auth import State
from app.server.telemetry import snapshot_to_json

router = APIRouter(prefix="/api", tags=["status"])


@router.get("/status", response_class=Response)
async def get_status(state: State) -> Response:
    """Latest state: mode, condition, trial, confidence, rendered boundary, force, faults,
    e-stop. ``simulated`` is true whenever any device is simulated. (On the event loop,
    like the e-stop: a supervisor watching status is never queued behind a flood.)"""
    snap = state.runtime.snapshot()
    cached = state.status_cache
    if cached is not None and cached[0] is snap:
        # the runtime gives the same object until a new snapshot is published (~100 Hz):
        # polls between two of them get the same bytes, not another encoding
        return Response(content=cached[1], media_type="application/json")
    # encoded here: the dict is JSON-safe already (finite floats, plain types), and
    # FastAPI's own encoder walked it again for half of each poll's cost (0.9 of 1.7 ms)
    out = snapshot_to_json(snap)
    # the console process's CPU priority (app.server.priority): asked, got, why not
    out["console_priority"] = state.console_priority
    # the e-stop that no load on the console delays (app.server.estop_station)
    out["estop_station"] = state.estop_station() if state.estop_station else None
    body = json.dumps(out, allow_nan=False).encode()
    state.status_cache = (snap, body)
    return Response(content=body, media_type="application/json")


@router.get("/camera.jpg", response_class=Response)
def camera_jpeg(state: State) -> Response:
    """The latest camera image (JPEG), for the operator screen; 503 when there is none.
    In simulation it is the simulated camera's (labelled so by ``/api/status``)."""
    import cv2

    frame = state.camera()
    if frame is None:
        raise HTTPException(status_code=503, detail="no camera image yet")
    t_s, rgb = frame
    cached = state.jpeg_cache
    if cached is not None and cached[0] == t_s and cached[1] is rgb:
        data = cached[2]  # every browser polls: encode each frame once
    else:
        ok, buf = cv2.imencode(
            ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, 80]
        )
        if not ok:
            raise HTTPException(status_code=500, detail="JPEG encoding failed")
        data = buf.tobytes()
        state.jpeg_cache = (t_s, rgb, data)
    return Response(
        content=data,
        media_type="image/jpeg",
        headers={"Cache-Control": "no-store", "X-Frame-Time-S": f"{t_s:.3f}"},
    )
