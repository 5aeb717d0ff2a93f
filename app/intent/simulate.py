"""SIMULATED collection recordings: the simulated eye doing the collection protocol
(:func:`app.sim.intent_fit.simulate_session`), written as CSV + sidecar with
``synthetic: true``, so the workflow can be tried without a tracker or a person."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from app.controller.intent_model import ScreenGeometryRecord
from app.intent.recording import RecordingSidecar, press_rows, write_recording


def write_simulated_recordings(
    out_dir: Path, *, sessions: int, presses: int, seed: int, participants: int = 1
) -> list[Path]:
    """Write ``sessions`` recordings ``sim_PXX_SYY.csv`` (+ .json) into ``out_dir``."""
    from app.sim.config import EyeConfig, ScreenConfig
    from app.sim.intent_fit import simulate_session

    if sessions < 1 or presses < 1 or participants < 1:
        raise ValueError("sessions, presses and participants must be >= 1")
    eye, scr = EyeConfig(), ScreenConfig()
    paths = []
    for k in range(sessions):
        t, x, y, valid, _, press_times = simulate_session(
            seed=seed * 1000 + k, presses=presses, eye=eye, screen=scr
        )
        press, _ = press_rows(t, press_times)
        who = f"SIM{k % participants + 1:02d}"
        side = RecordingSidecar(
            tracker="simulated eye (app.sim.eye)",
            rate_hz=eye.rate_hz,
            screen=ScreenGeometryRecord(
                width_px=scr.width_px,
                height_px=scr.height_px,
                width_cm=scr.width_cm,
                height_cm=scr.height_cm,
                distance_cm=scr.distance_cm,
            ),  # fmt: skip
            participant=who,
            date=dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            synthetic=True,
            notes=f"SIMULATION: seed {seed * 1000 + k}, {presses} presses",
        )
        path = Path(out_dir) / f"sim_{who}_S{k + 1:02d}.csv"
        paths.append(
            write_recording(path, t_s=t, x_px=x, y_px=y, valid=valid, press=press, sidecar=side)
        )
    return paths
