"""Replay of a recorded trial: a read-only :class:`~app.runtime.api.RuntimeHandle` whose
snapshots are rebuilt from the trial's traces at the replay position, so the console
shows the recorded scene (arm, ball, strip from ``qpos``), gaze, target, boundary, force
and plots as they were. A replay clock plays, pauses, seeks and runs at 0.25-4x.

The replay runs behind a console of its own (``gazeguide study replay DIR``): a live
console and its runtime are never touched. Commands sent to a replay (start, e-stop,
parameters) change nothing and are counted in ``ignored_commands``.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.runtime.api import Snapshot, TunableParams
from app.runtime.recorder import read_trial
from app.runtime.study_index import StudyIndex

SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0)
_STATE = {"success": "succeeded", "failure": "failed", "aborted": "stopped"}
NAN3 = (math.nan, math.nan, math.nan)


def replayable_trials(folder: str | Path) -> list[dict]:
    """Index rows of the study's trials that have traces, for the trial list."""
    folder = Path(folder)
    with StudyIndex(folder) as idx:
        rows = idx.trials("trace_dir IS NOT NULL")
    return [r for r in rows if (folder / r["trace_dir"]).is_dir()]


def trial_label(row: dict) -> str:
    from app.study.protocol import Condition

    cond = Condition(row["task"], row["assistance"], bool(row["intent_adjusted"])).label
    outcome = row["outcome"] or "incomplete"
    return f"#{row['id']} {row['participant']} {row['task']}, {cond}: {outcome}"


class _Stream:
    """One recorded stream as numpy columns, looked up by time (last row at or before)."""

    def __init__(self, frame) -> None:
        self.n = 0 if frame is None else len(frame)
        self.t = np.asarray(frame["t_s"], float) if self.n else np.zeros(0)
        self.cols: dict[str, Any] = (
            {c: frame[c].to_numpy() for c in frame.columns} if self.n else {}
        )

    def index_at(self, t_s: float) -> int | None:
        if self.n == 0:
            return None
        i = int(np.searchsorted(self.t, t_s, side="right")) - 1
        return None if i < 0 else i

    def get(self, col: str, i: int | None, default=math.nan):
        if i is None or col not in self.cols:
            return default
        v = self.cols[col][i]
        return v.item() if isinstance(v, np.generic) else v

    def vec(self, prefix: str, suffix: str, i: int | None) -> tuple[float, float, float]:
        return tuple(float(self.get(f"{prefix}_{a}_{suffix}", i)) for a in "xyz")


class RecordedTrial:
    """A trial's index row and traces; :meth:`snapshot_at` rebuilds the console's view."""

    def __init__(self, folder: str | Path, trial_id: int) -> None:
        folder = Path(folder)
        with StudyIndex(folder) as idx:
            row = idx.trial(trial_id)
        if row is None or not row["trace_dir"]:
            raise ValueError(f"{folder}: trial {trial_id} has no recorded traces")
        self.row = row
        data = read_trial(folder / row["trace_dir"])
        self.haptic = _Stream(data.get("haptic"))
        self.gaze = _Stream(data.get("gaze"))
        self.robot = _Stream(data.get("robot"))
        self.scene = _Stream(data.get("scene"))
        ev = data.get("events")
        self.attempt_t = (
            np.sort(ev["t_s"][ev["kind"] == "attempt"].to_numpy(float))
            if ev is not None and len(ev)
            else np.zeros(0)
        )
        times = [s.t[[0, -1]] for s in (self.haptic, self.robot, self.scene) if s.n]
        if not times:
            raise ValueError(f"{folder}: trial {trial_id} has empty traces")
        self.start_s = float(min(t[0] for t in times))
        self.end_s = float(max(t[1] for t in times))
        self._world_from_device = _device_rotation()

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def snapshot_at(self, t_s: float) -> Snapshot:
        """The view at recorded time ``t_s`` (s of the recording's clock)."""
        from app.controller.adjust import scaled_confidence

        r = self.row
        h, g, rb, sc = self.haptic, self.gaze, self.robot, self.scene
        hi, gi, ri, si = (s.index_at(t_s) for s in (h, g, rb, sc))
        ended = t_s >= self.end_s
        valid = bool(g.get("valid", gi, False))
        gaze_px = (float(g.get("image_x_px", gi)), float(g.get("image_y_px", gi)))
        gaze_ok = valid and all(math.isfinite(v) for v in gaze_px)
        target = g.vec("target", "world_m", gi)
        ci = float(g.get("confidence", gi, 0.0))
        mode = str(h.get("mode", hi, r["assistance"]))
        force = h.vec("force", "device_n", hi)
        guidance = (0.0, 0.0, 0.0)
        if mode == "guidance" and all(math.isfinite(v) for v in force):
            guidance = tuple(float(v) for v in self._world_from_device @ np.asarray(force))
        rendered = {
            "bottom_radius_m": float(h.get("bottom_radius_m", hi, 0.0)),
            "height_m": float(h.get("height_m", hi, 0.0)),
            "wall_angle_deg": float(h.get("wall_angle_deg", hi, 0.0)),
        }
        qpos = sc.get("qpos", si, None)
        extra: dict[str, Any] = {"replay": True, "trial_id": r["id"], "warnings": ()}
        if r["seed"] is not None:
            extra["scene_seed"] = int(r["seed"])
        return Snapshot(
            t_s=t_s,
            simulated=bool(r["simulated"]),
            task=r["task"],
            mode=mode if mode in ("none", "guidance", "boundary") else r["assistance"],
            intent_adjusted=bool(r["intent_adjusted"]),
            trial_state=_STATE.get(r["outcome"] or "", "stopped") if ended else "running",
            trial_number=int(r["id"]),
            trial_elapsed_s=max(0.0, t_s - self.start_s),
            attempts=int(np.searchsorted(self.attempt_t, t_s, side="right")),
            failure_reason=r["failure_reason"] if ended else None,
            gaze_px=gaze_px if gaze_ok else None,
            gaze_valid=gaze_ok,
            fixating=bool(g.get("fixating", gi, False)),
            p_intent=float(g.get("p_intent", gi, 0.0)),
            confidence=ci,
            scaled_confidence=scaled_confidence(ci),
            guidance_gain=float(h.get("guidance_gain", hi, 0.0)),
            target_world_m=target if all(math.isfinite(v) for v in target) else None,
            tool_world_m=rb.vec("tool", "world_m", ri),
            stylus_world_m=h.vec("stylus", "world_m", hi),
            proxy_world_m=h.vec("proxy", "world_m", hi),
            force_device_n=force,
            guidance_force_world_n=guidance,
            boundary_set=rendered,
            boundary_rendered=rendered,
            approach_axis_world=(0.0, 0.0, 1.0),
            estop=False,
            faults=(),
            loops=(),
            qpos=None if qpos is None else np.asarray(qpos, float),
            intent_model_synthetic=bool(r["simulated"]),
            extra=extra,
        )


def _device_rotation() -> np.ndarray:
    """R_world_device of the controller's workspace mapping (forces are recorded in the
    device frame; the console draws the guidance force in the world frame)."""
    from app.config.controller import ControllerConfig

    r = np.asarray(ControllerConfig().workspace.R_world_device, float).reshape(3, 3)
    return r


class ReplayRuntime:
    """The console's runtime for replaying the recorded trials of one study folder."""

    def __init__(self, folder: str | Path, trial_id: int | None = None) -> None:
        self.folder = Path(folder)
        self._lock = threading.Lock()
        self.trials = replayable_trials(self.folder)
        if not self.trials:
            raise ValueError(f"{self.folder}: no recorded trial with traces to replay")
        self.ignored_commands = 0
        self._cached: tuple | None = None
        self._speed = 1.0
        self._playing = False
        self._pos_s = 0.0
        self._wall0 = time.monotonic()
        self.trial: RecordedTrial
        self.select(trial_id if trial_id is not None else self.trials[0]["id"])

    # ---- replay controls --------------------------------------------------------------
    def select(self, trial_id: int) -> None:
        trial = RecordedTrial(self.folder, int(trial_id))
        with self._lock:
            self.trial = trial
            self._pos_s, self._playing = trial.start_s, False

    def play(self) -> None:
        with self._lock:
            if self._pos_locked() >= self.trial.end_s:
                self._pos_s = self.trial.start_s
            self._wall0, self._playing = time.monotonic(), True

    def pause(self) -> None:
        with self._lock:
            self._pos_s, self._playing = self._pos_locked(), False

    def seek(self, t_s: float) -> None:
        with self._lock:
            tr = self.trial
            self._pos_s = min(max(float(t_s), tr.start_s), tr.end_s)
            self._wall0 = time.monotonic()

    def set_speed(self, speed: float) -> None:
        if speed not in SPEEDS:
            raise ValueError(f"speed {speed!r}: one of {SPEEDS}")
        with self._lock:
            self._pos_s, self._wall0 = self._pos_locked(), time.monotonic()
            self._speed = float(speed)

    @property
    def playing(self) -> bool:
        with self._lock:
            self._pos_locked()
            return self._playing

    @property
    def speed(self) -> float:
        return self._speed

    def position_s(self) -> float:
        with self._lock:
            return self._pos_locked()

    def _pos_locked(self) -> float:
        if not self._playing:
            return self._pos_s
        pos = self._pos_s + (time.monotonic() - self._wall0) * self._speed
        if pos >= self.trial.end_s:  # the end: stop there
            self._pos_s, self._playing = self.trial.end_s, False
            return self._pos_s
        return pos

    # ---- RuntimeHandle ----------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The view at the replay position (the same object while it does not move, so
        the console's poller sees nothing new)."""
        with self._lock:
            trial, pos = self.trial, self._pos_locked()
            cached = self._cached
        if cached is not None and cached[0] is trial and cached[1] == pos:
            return cached[2]
        snap = trial.snapshot_at(pos)
        with self._lock:
            self._cached = (trial, pos, snap)
        return snap

    def params(self) -> TunableParams:
        r, snap = self.trial.row, self.snapshot()
        b = snap.boundary_rendered
        return TunableParams(
            task=r["task"],
            mode=r["assistance"],
            intent_adjusted=bool(r["intent_adjusted"]),
            bottom_radius_m=max(0.01, b["bottom_radius_m"] or 0.01),
            height_m=b["height_m"],
            wall_angle_deg=max(5.0, b["wall_angle_deg"] or 5.0),
        )

    def param_schema(self):
        """The embedded controller defaults' ranges (a replay changes no parameter)."""
        from app.runtime.params import default_schema

        return default_schema()

    def submit(self, command: Any) -> None:
        self.ignored_commands += 1  # a replay is read-only

    def station_line(self) -> None:
        """None: a replay has no core to stop (the console starts no e-stop station)."""
        return None

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        return None  # the console renders its own mirror of the recorded scene

    def close(self) -> None:
        with self._lock:
            self._playing = False
