"""Parameter presets for the console's menu: the paper's 8 boundary sets and the task
presets (SPEC section 6). Read from the controller's config when it provides them, else
the SPEC's table (the same numbers)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BoundaryPreset:
    """Initial boundary parameters (SI): S, H, theta."""

    label: str
    bottom_radius_m: float
    height_m: float
    wall_angle_deg: float
    task: str | None = None  # set for a task preset: selecting it also selects the task

    def update(self) -> dict:
        out = {
            "bottom_radius_m": self.bottom_radius_m,
            "height_m": self.height_m,
            "wall_angle_deg": self.wall_angle_deg,
        }
        if self.task is not None:
            out["task"] = self.task
        return out


# SPEC 6: (theta deg, H cm, S cm) per set
PAPER_SETS = {
    1: (30, 5, 3),
    2: (30, 5, 5),
    3: (30, 10, 3),
    4: (30, 10, 5),
    5: (60, 5, 3),
    6: (60, 5, 5),
    7: (60, 10, 3),
    8: (60, 10, 5),
}
TASK_SETS = {"cutting": 2, "grasping": 5}


def presets() -> list[BoundaryPreset]:
    """Task presets first, then the 8 sets, labelled as in the paper (theta, H, S)."""
    out = []
    for task, k in TASK_SETS.items():
        th, h, s = PAPER_SETS[k]
        out.append(BoundaryPreset(f"task: {task} (set {k})", s / 100, h / 100, th, task))
    for k, (th, h, s) in PAPER_SETS.items():
        out.append(
            BoundaryPreset(f"set {k}: theta {th} deg, H {h} cm, S {s} cm", s / 100, h / 100, th)
        )
    return out
