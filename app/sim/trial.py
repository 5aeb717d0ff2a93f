"""The result of one headless simulated trial (SIMULATION). The runner that builds the
system and drives it is :func:`app.system.trial.run_trial` (the composition root)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

ASSIST_MODES = ("none", "guidance", "boundary")
JSON_KEYS = (
    "task",
    "assist",
    "intent_adjusted",
    "seed",
    "success",
    "failure_reason",
    "time_s",
    "attempts",
    "retargets",
    "sim_time_s",
    "wall_time_s",
)
SETTLE_S = 2.0  # the boundary's H ramps up at 5 cm/s after a new target (a jump)


@dataclass(frozen=True)
class TrialResult:
    """One trial's outcome. ``time_s``: simulated s from the start of the reach to
    success or failure; ``sim_time_s``: all simulated time; ``wall_time_s``: wall clock.
    ``intent_adjusted`` is whether the intent adjusted the assistance: always False with
    assist ``"none"`` (no aid to adjust), whatever was asked for."""

    task: str
    assist: str
    intent_adjusted: bool
    seed: int
    success: bool
    failure_reason: str | None
    time_s: float
    attempts: int
    sim_time_s: float
    wall_time_s: float
    # target changes larger than the controller's new_target_distance_m after the first
    # acquisition (each restarts the boundary's H at 0), in every condition
    retargets: int = 0
    # not in the CLI's JSON: mechanism observables for tests and studies.
    # depth_errors_*: tool minus target along the camera's optical axis at each close
    # (m), against the true target and against the assist target the core had then.
    depth_errors_at_close_m: tuple[float, ...] = field(default=(), repr=False)
    assist_depth_errors_at_close_m: tuple[float, ...] = field(default=(), repr=False)
    # deepest the tool / the controller's proxy / the robot command the arm was going to
    # went into the rendered forbidden region once the boundary had settled on its target
    # (SETTLE_S after its last jump), the most the tool was deeper than the proxy and
    # than its command (the arm's own tracking), in metres. The command is sent at the
    # runtime's robot rate (20 Hz) and held in between, so a region moving onto it can
    # take it in before the next one.
    max_tool_penetration_m: float = field(default=0.0, repr=False)
    max_proxy_penetration_m: float = field(default=0.0, repr=False)
    max_command_penetration_m: float = field(default=0.0, repr=False)
    max_tool_beyond_proxy_m: float = field(default=0.0, repr=False)
    max_tool_beyond_command_m: float = field(default=0.0, repr=False)
    boundary_settled_s: float = field(default=0.0, repr=False)

    def to_json_dict(self) -> dict[str, Any]:
        """Exactly the CLI's JSON keys (issue 4)."""
        return {k: getattr(self, k) for k in JSON_KEYS}
