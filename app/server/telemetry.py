"""Snapshot -> JSON-safe dict, shared by GET /api/status and the /api/stream WebSocket."""

from __future__ import annotations

import math
from dataclasses import asdict, fields

from app.runtime.api import Snapshot

_SKIP = {"qpos", "extra", "loops"}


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
    ``camera_size_px``, ``operator`` and ``scene_seed`` (from ``extra``)."""
    out = {f.name: _clean(getattr(snap, f.name)) for f in fields(snap) if f.name not in _SKIP}
    out["loops"] = [_clean(asdict(lp)) for lp in snap.loops]
    f = snap.force_device_n
    out["force_norm_n"] = float(math.sqrt(sum(v * v for v in f)))
    extra = snap.extra or {}
    out["camera_size_px"] = _clean(extra.get("camera_size_px", [640, 480]))
    op = extra.get("operator")  # "simulated" | "person"; None: no browser operator
    out["operator"] = op.get("kind") if isinstance(op, dict) else op
    out["scene_seed"] = extra.get("scene_seed")
    return out
