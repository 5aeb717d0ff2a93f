"""Snapshot -> JSON-safe dict, shared by GET /api/status and the /api/stream WebSocket;
and the core's fault messages in plain words for the console and the operator page."""

from __future__ import annotations

import math
from dataclasses import asdict, fields

from app.runtime.api import Snapshot

_SKIP = {"qpos", "extra", "loops"}

# the core's fault sources (app.runtime.safety: "<source>: <Error>: <message>")
_PARTS = {
    "haptic": "The haptic device (stylus)",
    "haptic-write": "The haptic device (stylus)",
    "gaze": "Gaze tracking",
    "robot": "The robot",
    "robot-hold": "The robot",
    "world": "The simulation",
    "monitor": "The trial monitor",
}
_SAFE = "Force is zero and the robot holds; fix the cause, then re-arm."


def plain_fault(message: str) -> str:
    """One of the core's fault strings (``Snapshot.faults``) in words a study's
    supervisor reads at a glance, without a Python exception's form."""
    if message.startswith("e-stop"):
        return "E-stop pressed: force is zero and the robot holds. Re-arm to continue."
    if message.startswith("stylus data older"):
        return (
            "No fresh data from the stylus: force is zero and the robot holds until it comes back."
        )
    source, sep, rest = message.partition(": ")
    part = _PARTS.get(source)
    if not sep or part is None:
        return message
    kind, sep2, detail = rest.partition(": ")
    if not sep2 or not kind.replace("_", "").isalnum() or not kind[:1].isupper():
        detail = rest  # "<source>: <message>" without an exception's name
        kind = ""
    detail = detail.strip().rstrip(".")
    if kind == "DeviceDisconnected" or "disconnect" in detail.lower():
        return f"{part} is disconnected ({detail}). {_SAFE}"
    return f"{part} stopped with an error: {detail}. {_SAFE}"


def _clean(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, tuple | list):
        return [_clean(v) for v in x]
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if hasattr(x, "tolist"):
        return _clean(x.tolist())
    return x


def snapshot_to_json(snap: Snapshot) -> dict:
    """Every Snapshot field except the joint state, plus ``force_norm_n`` (|force|, N),
    ``camera_size_px``, ``operator``, ``scene_seed``, ``holding`` and ``warnings`` (from
    ``extra``) and ``faults_plain`` (each fault in plain words, :func:`plain_fault`)."""
    out = {f.name: _clean(getattr(snap, f.name)) for f in fields(snap) if f.name not in _SKIP}
    out["loops"] = [_clean(asdict(lp)) for lp in snap.loops]
    f = snap.force_device_n
    out["force_norm_n"] = float(math.sqrt(sum(v * v for v in f)))
    extra = snap.extra or {}
    out["camera_size_px"] = _clean(extra.get("camera_size_px", [640, 480]))
    op = extra.get("operator")  # "simulated" | "person"; None: no browser operator
    out["operator"] = op.get("kind") if isinstance(op, dict) else op
    out["scene_seed"] = extra.get("scene_seed")
    out["holding"] = bool(extra.get("holding", snap.estop or bool(snap.faults)))
    out["faults_plain"] = [plain_fault(m) for m in snap.faults]
    out["warnings"] = [str(w) for w in extra.get("warnings", ())]
    # the recorder's health (alive, recording, dropped_rows, lag_s, pid); None: none
    out["recorder"] = _clean(extra.get("recorder"))
    # the core process's life (alive, exit_code, restarts, reason); None: not reported
    out["core"] = _clean(extra.get("core"))
    return out
