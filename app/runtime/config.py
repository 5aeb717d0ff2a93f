"""Runtime configuration (the ``runtime`` section of the system config): the task it
starts with, loop rates, watchdog limits, robot command limits, recording, real-time
priority. Defaults are the embedded defaults; ``configs/runtime.yaml`` restates them.
Load with :func:`app.system.config.load_system_config`. The SPEC 3 tracking-loss rule is
the controller's (``controller.intent.tracking_loss_s``); which devices run is the
``devices`` section's.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from app.config.base import ConfigModel


class RecordingConfig(ConfigModel):
    """Per-trial traces (Arrow IPC streams) and the SQLite index of studies and trials."""

    enabled: bool = True
    dir: str = "runs"  # runs folder: <dir>/<study>/study.sqlite + traces; relative to the cwd
    flush_interval_s: float = Field(0.05, gt=0.0, le=0.1)  # crash window is <= this
    queue_max_batches: int = Field(256, ge=4, le=100_000)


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
    study: str = Field("default", min_length=1, max_length=100)

    @model_validator(mode="after")
    def _check_rates(self) -> RuntimeConfig:
        if self.robot_rate_hz > self.haptic_rate_hz:
            raise ValueError(
                f"robot_rate_hz {self.robot_rate_hz} must not exceed haptic_rate_hz "
                f"{self.haptic_rate_hz}"
            )
        return self
