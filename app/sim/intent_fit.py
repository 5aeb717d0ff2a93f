"""Fit the intent model the simulation uses, the way a user would (simulation).

Simulated participants do the collection protocol (SPEC 3) with the simulated eye:
coloured numbers are spread over the operator's screen; the eye looks around them,
then picks one, looks at it and presses space; that number moves to the screen centre
(the eye follows it) and the numbers are shuffled. Labels follow the paper's rule: the
``round(2 s x rate)`` valid samples before each press are ``intent``, everything else
``no intent``.

Training rows are the features (G1, G2, G3; ``app.controller.intent.gaze_features``) of
every window of ``round(2 s x rate)`` consecutive valid samples (a stride of a few
samples), each labelled by the majority of its samples' labels. The model is fitted
with ``IntentModel.fit`` and saved as JSON with ``metadata.synthetic = true``.

Regenerate the shipped file with ``python -m app.sim.intent_fit`` (deterministic).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from app.sim.config import EyeConfig, ScreenConfig
from app.sim.eye import Attention, PanePlacement, SimEye

DATA_DIR = Path(__file__).resolve().parent / "data"
SHIPPED_MODEL = DATA_DIR / "intent_model_sim_60hz.json"
DEFAULT_SEED = 2024
DEFAULT_SESSIONS = 8
DEFAULT_PRESSES = 12
N_NUMBERS = 9


def simulate_session(
    *,
    seed: int,
    presses: int = DEFAULT_PRESSES,
    eye: EyeConfig | None = None,
    screen: ScreenConfig | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One simulated collection session: arrays ``t_s, x_px, y_px, valid, intent``
    (screen px; ``intent`` per the paper's rule) and the press times (s)."""
    eye_cfg = eye or EyeConfig()
    scr = screen or ScreenConfig()
    rng = np.random.default_rng([int(seed), 101])
    # the collection screen is the whole screen: image px == screen px
    sim_eye = SimEye(
        eye_cfg,
        scr,
        (scr.width_px, scr.height_px),
        lambda p: (p[0], p[1]),
        pane=PanePlacement.full_screen(scr),
        rng=np.random.default_rng([int(seed), 102]),
    )
    centre = (scr.width_px / 2.0, scr.height_px / 2.0, 0.0)

    def layout():
        # numbers on a jittered 3x3 grid over the screen (px)
        pts = []
        for i in range(3):
            for j in range(3):
                x = scr.width_px * (0.2 + 0.3 * j) + rng.uniform(-80, 80)
                y = scr.height_px * (0.2 + 0.3 * i) + rng.uniform(-60, 60)
                pts.append((float(x), float(y), 0.0))
        return tuple(pts)

    dt = 1e-3
    t = 0.0
    press_times = []
    for _ in range(presses):
        numbers = layout()
        chosen = numbers[int(rng.integers(N_NUMBERS))]
        scan_s = float(rng.uniform(2.0, 6.0))
        look_s = float(rng.uniform(2.3, 3.5))
        follow_s = float(rng.uniform(0.6, 1.2))
        att_scan = Attention(target_world_m=chosen, tool_world_m=centre, obstacles_world_m=numbers)
        att_look = att_scan
        att_centre = Attention(target_world_m=centre, tool_world_m=centre, obstacles_world_m=())
        sim_eye.set_phase("scan", t)
        t_end = t + scan_s
        while t < t_end:
            t += dt * 10
            sim_eye.advance(t, att_scan)
        sim_eye.set_phase("look_ahead", t)
        t_end = t + look_s
        while t < t_end:
            t += dt * 10
            sim_eye.advance(t, att_look)
        press_times.append(t)
        # the number moves to the centre; the eye follows it there
        sim_eye.set_phase("idle", t)
        sim_eye.aim_at("target", 0, t)
        t_end = t + follow_s
        while t < t_end:
            t += dt * 10
            sim_eye.advance(t, att_centre)
    samples = sim_eye.drain()
    ts = np.array([s.t_s for s in samples])
    xs = np.array([s.x_px for s in samples])
    ys = np.array([s.y_px for s in samples])
    valid = np.array([s.valid for s in samples], bool)
    n = round(2.0 * eye_cfg.rate_hz)
    intent = np.zeros(len(samples), bool)
    for tp in press_times:
        idx = np.flatnonzero(valid & (ts < tp))[-n:]
        intent[idx] = True
    return ts, xs, ys, valid, intent, np.array(press_times)


def windows(xs, ys, valid, intent, *, n: int, stride: int = 3):
    """Features and majority labels of every ``n``-valid-sample window (stride)."""
    from app.controller.intent import gaze_features

    vx, vy, vl = xs[valid], ys[valid], intent[valid]
    X, y = [], []
    for end in range(n, len(vx) + 1, stride):
        g = gaze_features(vx[end - n : end], vy[end - n : end])
        X.append((float(g[0]), float(g[1]), float(g[2])))
        y.append(int(vl[end - n : end].mean() >= 0.5))
    return np.asarray(X), np.asarray(y)


def fit_sim_intent_model(
    *,
    seed: int = DEFAULT_SEED,
    sessions: int = DEFAULT_SESSIONS,
    presses: int = DEFAULT_PRESSES,
    eye: EyeConfig | None = None,
):
    """Fit an ``IntentModel`` on simulated collection sessions (deterministic per seed)."""
    from app.controller.intent import IntentModel

    eye_cfg = eye or EyeConfig()
    n = round(2.0 * eye_cfg.rate_hz)
    Xs, ys = [], []
    for k in range(sessions):
        _, xs, yv, valid, intent, _ = simulate_session(
            seed=seed * 1000 + k, presses=presses, eye=eye_cfg
        )
        X, y = windows(xs, yv, valid, intent, n=n)
        Xs.append(X)
        ys.append(y)
    X, y = np.concatenate(Xs), np.concatenate(ys)
    model = IntentModel(
        rate_hz=eye_cfg.rate_hz,
        unit="px",
        metadata={
            "synthetic": True,
            "source": "simulated eye, collection protocol (app.sim.intent_fit)",
            "seed": int(seed),
            "sessions": int(sessions),
            "presses_per_session": int(presses),
            "label_rule": "2 s of valid samples before each press = intent; windows by majority",
        },
    )
    return model.fit(X, y)


def load_sim_intent_model(path: Path | None = None):
    """The shipped (or given) simulation intent model."""
    from app.controller.intent import IntentModel

    return IntentModel.from_json(Path(path or SHIPPED_MODEL).read_text())


_FITTED: dict = {}


def sim_intent_model_for(eye: EyeConfig):
    """The intent model for a simulated eye: the shipped one when it was fitted at this
    eye's rate, else one fitted now (same protocol, about 4 s) and kept for the process."""
    shipped = load_sim_intent_model()
    if shipped.rate_hz == eye.rate_hz:
        return shipped
    if eye not in _FITTED:
        _FITTED[eye] = fit_sim_intent_model(eye=eye)
    return _FITTED[eye]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Refit the simulation's intent model (synthetic).")
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--sessions", type=int, default=DEFAULT_SESSIONS)
    ap.add_argument("--out", type=Path, default=SHIPPED_MODEL)
    args = ap.parse_args(argv)
    model = fit_sim_intent_model(seed=args.seed, sessions=args.sessions)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(model.to_json() + "\n")
    print(json.dumps({"written": str(args.out), "n_samples": model.metadata.get("n_samples")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
