"""Tuning of our filter's defaults for ``bench/gaze_detectors.py --tune``.

One grid over the filter's main physical parameters; every setting is scored on every
scored real recording at every rate (sample-level kappa, fixation vs not) and on the
simulated tuning seeds (0-9, both profiles). A fold's choice is, among the settings whose
mean kappa on the simulated tuning seeds stays at or above the issue's floor for the
simulated sets (0.79 remote-60Hz, 0.84 lab-500Hz), the one with the largest *worst
margin* over its tuning recordings' five rates (mean kappa - 0.80, the goal). (Until
session 4 the simulated profiles entered the worst margin against the previous filter's
figures, 0.787 and 0.854; that made the simulation, which has no post-saccadic
oscillation, decide every choice. The floor is now a constraint, as the issue states it.)
The report recordings of a fold play no part in its choice. The remote-noise condition is
report-only. Settings whose worst margins tie (to :data:`TIE`) are told apart by their mean
margin over the five rates (since session 5: before, the grid's first value won a tie,
which let a rule that acts only at some rates, where the worst rate is not, be chosen off
by the order of the grid).
"""

from __future__ import annotations

import itertools

import numpy as np

from app.gaze.fixation import FIXATION, FixationConfig, label_recording

GRID = {
    "saccade_speed_floor_deg_s": (15.0, 20.0),
    "settle_speed_k": (4.0, 6.0),
    "settle_threshold_ratio": (0.7, 0.8, 1.0),
    "onset_k_at_floor": (0.5, 1.0),
    "event_confirm_within_s": (0.0, 0.004),
    "onset_span_s": (0.0, 0.005),
    "onset_move_k": (0.0, 2.0),
}
GOAL_REAL = 0.80
FLOOR_SIMULATED = {"remote-60Hz": 0.79, "lab-500Hz": 0.84}
TIE = 5e-5  # worst margins closer than this tie (kappa rounds to 4 places in the reports)


def grid_configs():
    keys = list(GRID)
    for values in itertools.product(*(GRID[k] for k in keys)):
        yield dict(zip(keys, values, strict=True))


def score_grid(real_by_rate, sim_by_profile, kappa_real, kappa_sim):
    """[(params, {rate: {recording: kappa}}, {profile: mean kappa})] for the grid."""
    rows = []
    for params in grid_configs():
        cfg = FixationConfig(**params)
        real = {
            rate: {
                name: kappa_real(
                    tr,
                    label_recording(
                        tr.t_s, tr.x_px, tr.y_px, tr.valid, config=cfg, geometry=tr.geometry
                    )
                    == FIXATION,
                )  # fmt: skip
                for name, tr in traces.items()
            }
            for rate, traces in real_by_rate.items()
        }
        sim = {
            prof: float(np.mean([kappa_sim(r, cfg) for r in recs]))
            for prof, recs in sim_by_profile.items()
        }
        rows.append((params, real, sim))
    return rows


def choose(rows, tune_names) -> tuple[dict, float]:
    """The setting with the largest worst margin on ``tune_names`` among those that keep
    the simulated floor, a tie going to the larger mean margin (module docstring)."""
    kept = []  # (worst margin, mean margin, params) of the settings that keep the floor
    for params, real, sim in rows:
        if any(sim[p] < FLOOR_SIMULATED[p] for p in sim):
            continue
        margins = [np.mean([real[r][n] for n in tune_names]) - GOAL_REAL for r in real]
        kept.append((float(min(margins)), float(np.mean(margins)), params))
    if not kept:
        raise ValueError("no setting of the grid keeps the simulated floor")
    top = max(k[0] for k in kept)
    worst, _, best = max((k for k in kept if k[0] >= top - TIE), key=lambda k: k[1])
    return best, worst
