"""Whole simulated trials through the runtime core (mechanisms, not outcomes)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from app.sim.trial import JSON_KEYS, run_trial  # noqa: E402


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


def test_arm_follows_the_boundary_proxy_within_a_few_mm():
    # the robot is commanded (20 Hz) to the controller's proxy; the simulated arm must not
    # go more than a few mm deeper into the forbidden region than that proxy
    for task, seed in (("grasping", 2), ("cutting", 2)):
        r = run_trial(task=task, assist="boundary", seed=seed)
        assert r.boundary_settled_s > 1.0  # the boundary was up on a settled target
        assert r.max_tool_beyond_proxy_m < 0.008


def test_boundary_keeps_the_tool_within_a_few_mm_of_the_allowed_region():
    r = run_trial(task="grasping", assist="boundary", seed=1)
    assert r.boundary_settled_s > 1.0
    assert r.max_tool_penetration_m < 0.008


@pytest.mark.slow
def test_guidance_reduces_the_depth_error_at_closing():
    """Depth (camera optical axis) error of the tool to the assist target at the first
    close, mean over simulated participants of both tasks: smaller with guidance."""
    errs = {}
    for assist in ("none", "guidance"):
        e = []
        for task in ("grasping", "cutting"):
            for seed in range(4):
                r = run_trial(task=task, assist=assist, seed=seed, stop_after_attempts=1)
                if r.assist_depth_errors_at_close_m:
                    e.append(abs(r.assist_depth_errors_at_close_m[0]))
        assert len(e) >= 6
        errs[assist] = float(np.mean(e))
    assert errs["guidance"] < errs["none"]
