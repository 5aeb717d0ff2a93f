"""bench/estop.py end to end, small (SIMULATION): the demo idle and under one
observer's GUI flood, the four e-stop paths (HTTP, the panel's button through a real
viser connection and the console's gate, the e-stop station's own port, and the
station's page clicked in Chromium). What it
checks is that every e-stop lands and every figure is there, never a latency (the
bench's figures are for the README, measured on a known load)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_the_estop_bench_measures_both_paths_and_status():
    cmd = [sys.executable, str(REPO / "bench" / "estop.py"), "--json"]
    cmd += ["--loads", "idle", "gui_flood", "--samples", "2", "--observers", "1"]
    cmd += ["--warmup-s", "1", "--status-s", "0.5", "--timeout-s", "60"]
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert "estop_panel_error" not in out and "estop_page_error" not in out, out
    prefixes = ("estop_idle", "estop_gui_flood", "estop_panel_gui_flood")
    stations = ("estop_station_idle", "estop_station_gui_flood")
    pages = ("estop_page_idle", "estop_page_gui_flood")
    for prefix in (*prefixes, *stations, *pages):
        assert out[f"{prefix}_timeouts"] == 0, out
        assert out[f"{prefix}_samples"] >= 1, out  # a sample needs force first
        assert out[f"{prefix}_p99_ms"] > 0.0
    for load in ("idle", "gui_flood"):
        # the station answered only once the core had zeroed the force, every time
        assert out[f"estop_station_{load}_unconfirmed"] == 0, out
        assert out[f"estop_station_{load}_answer_p99_ms"] > 0.0
        # and the station's page in Chromium showed its "force zero" answer every time
        assert out[f"estop_page_{load}_unconfirmed"] == 0, out
        assert out[f"estop_page_{load}_answer_p99_ms"] > 0.0
        assert out[f"status_{load}_polls_per_s"] > 0.0
        assert f"{load}_load_average_1min" in out
    assert out["gui_flood_responses"].get("sent", 0) > 0  # the flood did run
