"""Runtime configuration (the ``runtime`` section of the system config): the task it
starts with, loop rates, watchdog limits, robot command limits, recording, real-time
priority. Defaults are the embedded defaults; ``configs/runtime.yaml`` restates them.
Load with :func:`app.system.config.load_system_config`. The SPEC 3 tracking-loss rule is
the controller's (``controller.intent.tracking_loss_s``); which devices run is the
``devices`` section's.
"""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, field_validator, model_validator

from app.config.base import ConfigModel


class RecordingConfig(ConfigModel):
    """Per-trial traces (Arrow IPC streams while a trial runs, Parquet once it closed)
    and the SQLite index of studies and trials. Off unless asked for (``demo --record``,
    ``--set runtime.recording.enabled=true``): a run without it writes no file."""

    enabled: bool = False
    # the recordings root (the runs folder): absolute, or relative to the working
    # directory and inside it; every study folder and trace lies inside it (a study is a
    # folder name, never a path), and the recorder checks that again before writing
    dir: str = Field("runs", min_length=1)
    flush_interval_s: float = Field(0.05, gt=0.0, le=0.1)  # crash window is <= this
    queue_max_batches: int = Field(256, ge=4, le=100_000)
    # SCHED_FIFO priority of the recorder process when the core asks for real-time
    # priority (runtime.realtime.priority_enabled), below the core's: beside three
    # software-rendering browsers on two cores, a normal-priority recorder fell seconds
    # behind and dropped rows; it needs a few % of a core, in bursts at trial close
    priority: int = Field(10, ge=1, le=98)

    @field_validator("dir")
    @classmethod
    def _inside_working_dir(cls, v: str) -> str:
        if "\x00" in v:
            raise ValueError("the recordings folder's path holds a NUL character")
        if not os.path.isabs(v):
            norm = os.path.normpath(v)
            if norm == ".." or norm.startswith(".." + os.sep):
                raise ValueError(
                    f"recordings folder {v!r} leaves the working directory (it resolves to "
                    f"{norm!r}): give a folder inside it, or an absolute path"
                )
        return v


class RealtimeConfig(ConfigModel):
    """How the real-time core process paces itself."""

    priority_enabled: bool = True  # try SCHED_FIFO; warn and carry on when refused
    priority: int = Field(50, ge=1, le=99)
    cpu_affinity: list[int] | None = None  # e.g. [1]; None leaves the OS to choose
    spin_s: float = Field(0.0003, ge=0.0, le=0.002)  # sleep until this before a tick


class RuntimeConfig(ConfigModel):
    """Rates (Hz), watchdog ages (s) and robot command limits (world frame, m, m/s)."""

    # the task the runtime starts with (its preset boundary: controller.tasks.<task>)
    task: Literal["grasping", "cutting"] = "grasping"
    haptic_rate_hz: float = Field(1000.0, ge=100.0, le=5000.0)
    robot_rate_hz: float = Field(20.0, ge=1.0, le=500.0)
    # snapshots into shared memory: at least this often, and on every new gaze sample
    # (publish_on_gaze) so the console's gaze marker waits for no timer
    publish_rate_hz: float = Field(100.0, ge=1.0, le=250.0)
    publish_on_gaze: bool = True
    gaze_rate_hz: float | None = Field(None, ge=1.0, le=2000.0)  # None: the tracker's rate
    stylus_max_age_s: float = Field(0.005, gt=0.0, le=0.1)
    robot_max_step_m: float = Field(0.02, gt=0.0, le=0.2)  # per robot command
    robot_max_speed_m_s: float = Field(0.3, gt=0.0, le=2.0)
    # Between the regular robot commands, a boundary that moves onto the held command
    # (rising confidence tightens it) triggers an extra, allowed command at most this often.
    robot_boundary_update_min_s: float = Field(0.005, ge=0.001, le=0.05)
    stats_window: int = Field(2000, ge=10, le=100_000)  # periods kept per loop for p99
    recording: RecordingConfig = Field(default_factory=RecordingConfig)
    realtime: RealtimeConfig = Field(default_factory=RealtimeConfig)
    # a folder name under the runs folder: letters, digits, _ . - (no path)
    study: str = Field("default", min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][\w.-]*$")

    @model_validator(mode="after")
    def _check_rates(self) -> RuntimeConfig:
        if self.recording.priority >= self.realtime.priority:
            raise ValueError(
                f"recording.priority {self.recording.priority} must be below "
                f"realtime.priority {self.realtime.priority} (the haptic loop comes first)"
            )
        if self.robot_rate_hz > self.haptic_rate_hz:
            raise ValueError(
                f"robot_rate_hz {self.robot_rate_hz} must not exceed haptic_rate_hz "
                f"{self.haptic_rate_hz}"
            )
        return self
