"""Whole simulated trials through the runtime core (mechanisms, not outcomes)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.sim.trial import JSON_KEYS  # noqa: E402
from app.system.config import SystemConfig  # noqa: E402
from app.system.trial import run_trial as run_system_trial  # noqa: E402


def run_trial(**kw):
    """A trial with the embedded defaults (the system config of no --config)."""
    return run_system_trial(SystemConfig(), **kw)


def test_trial_is_deterministic_per_seed():
    a = run_trial(task="cutting", assist="boundary", seed=5, max_sim_s=6.5)
    b = run_trial(task="cutting", assist="boundary", seed=5, max_sim_s=6.5)
    da, db = a.to_json_dict(), b.to_json_dict()
    da.pop("wall_time_s")
    db.pop("wall_time_s")
    assert da == db
    assert a.depth_errors_at_close_m == b.depth_errors_at_close_m


def test_bad_assist_mode_is_refused():
    with pytest.raises(ValueError, match="assist 'push'"):
        run_trial(task="grasping", assist="push", seed=0)


def test_cli_prints_exactly_the_issue_json(capsys):
    from app.cli import main

    rc = main(
        ["trial", "--task", "grasping", "--assist", "none", "--seed", "0", "--headless", "--json"]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert tuple(out) == JSON_KEYS
    assert out["task"] == "grasping" and out["assist"] == "none" and out["seed"] == 0
    # assist none: there is no aid for the intent to adjust, so it reports false
    assert out["intent_adjusted"] is False
    assert (out["failure_reason"] is None) == out["success"]
    assert out["sim_time_s"] >= out["time_s"] >= 0.0


def test_intent_adjusted_is_reported_only_where_there_is_an_aid_to_adjust():
    short = dict(task="grasping", seed=0, max_sim_s=0.2)
    assert run_trial(assist="guidance", **short).intent_adjusted is True
    assert run_trial(assist="boundary", intent_adjusted=False, **short).intent_adjusted is False
    assert run_trial(assist="none", intent_adjusted=True, **short).intent_adjusted is False


# Boundary mode, once the boundary has settled on its target. The controller keeps its
# proxy and the robot command allowed on every tick (proxy penetration 0); the runtime
# sends that command at 20 Hz and the simulated arm goes to it. Two parts of the tool's
# penetration: the arm's own tracking (tool beyond its command; bounded here), and a
# region still moving (intent adjustment) taking in the held command before the next one
# (the command's penetration: up to ~7 mm on cutting seed 5; the controller's to bound).
TOOL_BEYOND_COMMAND_BOUND_M = 0.003


def _boundary(task: str, seed: int, *, intent: bool):
    r = run_trial(task=task, assist="boundary", intent_adjusted=intent, seed=seed)
    assert r.boundary_settled_s > 1.0  # the boundary was up on a settled target
    assert r.max_proxy_penetration_m < 1e-4  # the controller's proxy stays allowed
    return r


def test_boundary_keeps_the_tool_within_3mm_of_the_allowed_region_without_intent():
    # intent adjustment off: the settled region stands still, so each command stays
    # allowed while the arm goes to it; the tool is then at most the arm's tracking deep
    # (these seeds: 1.3-2.6 mm in the straight-on camera's scenes)
    for task, seed in (("grasping", 7), ("grasping", 2), ("cutting", 1), ("cutting", 9)):
        r = _boundary(task, seed, intent=False)
        assert r.max_command_penetration_m < 1e-4
        assert r.max_tool_penetration_m < TOOL_BEYOND_COMMAND_BOUND_M, (task, seed)


# With intent adjustment on, the region keeps tightening after it settles (S shrinks, H
# and theta rise at their rate limits) and can move onto the robot command held between
# two 20 Hz commands; the core then sends the nearest allowed point at once (every 5 ms
# at most), so the command is at most ~one 5 ms region step inside (before that fix:
# 6.9 mm on cutting seed 5) and the tool at most the arm's tracking of a moving command.
INTENT_COMMAND_BOUND_M = 0.001
INTENT_TOOL_BOUND_M = 0.005


def test_boundary_keeps_the_tool_within_5mm_of_the_allowed_region_with_intent():
    for task, seed in (("cutting", 5), ("grasping", 2)):
        r = _boundary(task, seed, intent=True)
        assert r.max_command_penetration_m < INTENT_COMMAND_BOUND_M, (task, seed)
        assert r.max_tool_penetration_m < INTENT_TOOL_BOUND_M, (task, seed)


@pytest.mark.slow
def test_boundary_tool_penetration_bounds_hold_for_seeds_0_to_9():
    for task in ("grasping", "cutting"):
        for seed in range(10):
            for intent in (False, True):
                r = run_trial(task=task, assist="boundary", intent_adjusted=intent, seed=seed)
                assert r.max_proxy_penetration_m < 1e-4
                if intent:
                    assert r.max_command_penetration_m < INTENT_COMMAND_BOUND_M, (task, seed)
                    assert r.max_tool_penetration_m < INTENT_TOOL_BOUND_M, (task, seed)
                else:
                    assert r.max_tool_penetration_m < TOOL_BEYOND_COMMAND_BOUND_M, (task, seed)


def test_simulated_operator_is_taught_the_controllers_mapping():
    """The simulated hand believes the stylus-to-world mapping the core's controller
    uses (camera-aligned by default: it follows the watched camera's pose). On merged
    main the hand was taught the fixed mapping while the controller ran the
    camera-aligned one, so the hand went elsewhere than it meant and trials timed out,
    with a retarget at every glance (the two open defects this replaces)."""
    from app.system.build import build_core, build_devices

    cfg = SystemConfig()
    assert cfg.controller.workspace.orientation == "camera_aligned"
    for task in ("grasping", "cutting"):
        devices = build_devices(cfg, task=task, seed=3)
        try:
            core = build_core(devices, cfg)
            believed = devices.sim.world.mapping
            for p in ((0.0, 0.0, 0.0), (0.03, -0.02, 0.01), (-0.05, 0.04, -0.03)):
                world_m = np.asarray(core.assist.device_to_world(p))
                np.testing.assert_allclose(
                    believed.A @ np.asarray(p) + believed.b, world_m, atol=1e-9
                )
            # the fixed mapping (what the hand was taught before) is another one here,
            # so this check tells the two apart
            fixed = cfg.controller.workspace.mapping().device_to_world((0.0, 0.0, 0.03))
            assert not np.allclose(fixed, core.assist.device_to_world((0.0, 0.0, 0.03)))
        finally:
            for dev in devices.all():
                dev.close()


@pytest.mark.slow
def test_guidance_reduces_the_depth_error_at_closing():
    """Depth (camera optical axis) error of the tool to the assist target at the first
    close, mean over simulated participants of both tasks: smaller with guidance.

    Paired per task and seed (the same participant and scene in both conditions), over
    the pairs where both trials reached a close: since #10 a trial can fail before any
    close (the ball knocked off its stand, an obstacle hit, the strip pushed by the open
    blades), so there is no first close to measure in about half of them."""
    pairs = []
    for task in ("grasping", "cutting"):
        for seed in range(8):
            first = {}
            for assist in ("none", "guidance"):
                r = run_trial(task=task, assist=assist, seed=seed, stop_after_attempts=1)
                if r.assist_depth_errors_at_close_m:
                    first[assist] = abs(r.assist_depth_errors_at_close_m[0])
            if len(first) == 2:
                pairs.append((first["none"], first["guidance"]))
    assert len(pairs) >= 6, pairs
    none, guided = np.mean(pairs, axis=0)
    assert guided < none, pairs


@pytest.mark.slow
def test_unassisted_cutting_fails_in_at_least_2_of_any_10_consecutive_seeds():
    """SIMULATION: with the shipped defaults the cutting task can fail without help (the
    depth the operator cannot see puts the scissors beside or onto the strip)."""
    failed = [not run_trial(task="cutting", assist="none", seed=s).success for s in range(20)]
    for start in range(0, 11):
        assert sum(failed[start : start + 10]) >= 2, (start, failed)


@pytest.mark.slow
def test_targets_are_stable_median_at_most_one_retarget_per_trial():
    """Glances at obstacles and the hand do not move the target: with the shipped
    defaults the median number of target jumps after the first is at most 1."""
    counts = [
        run_trial(task=task, assist="none", seed=s).retargets
        for task in ("grasping", "cutting")
        for s in range(8)
    ]
    assert float(np.median(counts)) <= 1.0, counts
