"""Seeded synthetic eye-tracker recordings with known ground truth (simulation).

Everything here is *simulated*. A recording is a sequence of fixations and saccades of a
simulated eye, sampled by a simulated tracker:

- Fixations: duration log-normal (median 0.25 s, clipped to 0.08-1.5 s); inside, a slow
  random-walk drift (0.15 deg/sqrt(s)) and microsaccades (1.2 /s, 0.1-0.5 deg, 12-20 ms).
  Microsaccades and drift are part of the fixation in the ground truth.
- Saccades: amplitude gamma (shape 2, mean 8 deg, 1-25 deg), to a point kept on the
  screen; duration from the main sequence ``21 ms + 2.2 ms/deg``; minimum-jerk position
  profile (bell-shaped velocity, peak ~1.9 A / D).
- Blinks (0.25 /s, 100-300 ms, during fixations): samples lost, framed by 20 ms of
  lid artefact (the reported y drops up to 1.5 deg) labelled ``BLINK``.
- Tracker: nominal rate with Gaussian timestamp jitter (kept increasing), rows dropped
  entirely (no sample at all), single-sample losses, loss bursts, one-eye-invalid samples
  (x/y reported, ``valid`` False as the SPEC requires), and measurement noise: per axis
  Gaussian, AR(1)-correlated (remote trackers filter their output), its SD scaled per
  recording by a log-normal factor (people differ; the filter must adapt).

Two fixed tracker profiles (chosen before any tuning of the filter, and not changed
after): :data:`REMOTE_60HZ` (a remote tracker, ~0.3 deg RMS noise) and
:data:`LAB_500HZ` (a tower/lab tracker, ~0.03 deg RMS noise).

Ground truth codes: :data:`TRUE_FIXATION` 0, :data:`TRUE_SACCADE` 1, :data:`TRUE_BLINK` 3.
Lost samples keep the code of the eye's true state; compare only where ``valid``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.gaze.geometry import ScreenGeometry

TRUE_FIXATION, TRUE_SACCADE, TRUE_BLINK = 0, 1, 3

#: The screen every synthetic recording is drawn on (a 24" 16:9 monitor at 60 cm).
DEFAULT_SCREEN = ScreenGeometry(
    width_px=1920, height_px=1080, width_cm=53.1, height_cm=29.9, distance_cm=60.0
)


@dataclass(frozen=True, slots=True, kw_only=True)
class TrackerProfile:
    """A simulated eye tracker's sampling and noise (all in s, deg, probabilities per
    sample, rates per second)."""

    name: str
    rate_hz: float
    noise_deg: float  # per-axis noise SD (deg), before the per-recording factor
    noise_ar: float  # AR(1) coefficient of the noise (0 = white)
    noise_factor_sd: float  # SD of ln(per-recording noise factor)
    jitter_s: float  # timestamp jitter SD
    row_drop_prob: float  # a sample missing entirely (timestamp gap)
    loss_prob: float  # single lost sample (NaN)
    burst_rate_hz: float  # loss bursts per second
    burst_s: tuple[float, float]  # loss burst duration range
    one_eye_prob: float  # x/y reported but one eye invalid
    blink_rate_hz: float = 0.25


REMOTE_60HZ = TrackerProfile(
    name="remote-60Hz",
    rate_hz=60.0,
    noise_deg=0.30,
    noise_ar=0.4,
    noise_factor_sd=0.35,
    jitter_s=0.0015,
    row_drop_prob=0.01,
    loss_prob=0.02,
    burst_rate_hz=0.15,
    burst_s=(0.05, 0.3),
    one_eye_prob=0.01,
)

LAB_500HZ = TrackerProfile(
    name="lab-500Hz",
    rate_hz=500.0,
    noise_deg=0.03,
    noise_ar=0.0,
    noise_factor_sd=0.35,
    jitter_s=0.00005,
    row_drop_prob=0.002,
    loss_prob=0.002,
    burst_rate_hz=0.05,
    burst_s=(0.02, 0.15),
    one_eye_prob=0.002,
)

PROFILES = {p.name: p for p in (REMOTE_60HZ, LAB_500HZ)}


@dataclass(frozen=True, slots=True)
class SyntheticRecording:
    """A simulated recording: per-sample time (s), reported gaze (screen px, NaN when
    lost), validity (both eyes tracked and finite), per-eye validity, and the true state
    codes. ``true_x_px``/``true_y_px`` are the eye's true gaze point."""

    t_s: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray
    valid: np.ndarray
    left_valid: np.ndarray
    right_valid: np.ndarray
    truth: np.ndarray
    true_x_px: np.ndarray
    true_y_px: np.ndarray
    profile: TrackerProfile
    geometry: ScreenGeometry
    seed: int


def _eye_trajectory(
    rng: np.random.Generator,
    t: np.ndarray,
    half_w_deg: float,
    half_h_deg: float,
    blink_rate_hz: float,
):
    """True gaze (deg from the screen centre) and state at the times ``t``."""
    n = t.size
    x = np.empty(n)
    y = np.empty(n)
    state = np.empty(n, dtype=np.uint8)
    blink = np.zeros(n, dtype=bool)
    artefact = np.zeros(n, dtype=bool)
    art_dy = np.zeros(n)
    pos = np.array([rng.uniform(-0.6, 0.6) * half_w_deg, rng.uniform(-0.6, 0.6) * half_h_deg])
    tcur = t[0] - rng.uniform(0, 0.2)
    i = 0
    end = t[-1]
    while tcur <= end:
        # fixation
        dur = float(np.clip(rng.lognormal(np.log(0.25), 0.45), 0.08, 1.5))
        t_end = tcur + dur
        j = int(np.searchsorted(t, t_end, side="left"))
        idx = np.arange(i, j)
        if idx.size:
            tt = t[idx] - tcur
            # drift: random walk sampled at the sample times
            dt = np.diff(np.concatenate(([0.0], tt)))
            drift = np.cumsum(rng.normal(0, 1, (idx.size, 2)) * np.sqrt(dt)[:, None] * 0.15, axis=0)
            # microsaccades: steps with a minimum-jerk profile
            ms = np.zeros((idx.size, 2))
            n_ms = rng.poisson(1.2 * dur)
            for _ in range(n_ms):
                t0 = rng.uniform(0.03, max(dur - 0.03, 0.031))
                amp = rng.uniform(0.1, 0.5)
                ang = rng.uniform(0, 2 * np.pi)
                d = rng.uniform(0.012, 0.02)
                tau = np.clip((tt - t0) / d, 0.0, 1.0)
                s = tau**3 * (10 - 15 * tau + 6 * tau * tau)
                ms += s[:, None] * (amp * np.array([np.cos(ang), np.sin(ang)]))[None, :]
            x[idx] = pos[0] + drift[:, 0] + ms[:, 0]
            y[idx] = pos[1] + drift[:, 1] + ms[:, 1]
            state[idx] = TRUE_FIXATION
            pos = np.array([x[idx[-1]], y[idx[-1]]])
            # a blink inside a long enough fixation
            # (only fixations over 0.3 s, about 60 % of fixation time, can hold one)
            if dur > 0.3 and rng.random() < min(1.0, blink_rate_hz * dur / 0.6):
                b0 = tcur + rng.uniform(0.05, dur - 0.25)
                b1 = b0 + rng.uniform(0.1, min(0.3, dur - 0.05 - (b0 - tcur)))
                inb = (t[idx] >= b0) & (t[idx] < b1)
                blink[idx[inb]] = True
                pre = (t[idx] >= b0 - 0.02) & (t[idx] < b0)
                post = (t[idx] >= b1) & (t[idx] < b1 + 0.02)
                artefact[idx[pre | post]] = True
                # the lid drags the pupil estimate down toward the blink
                ramp_pre = np.clip(1 - (b0 - t[idx]) / 0.02, 0, 1)
                ramp_post = np.clip(1 - (t[idx] - b1) / 0.02, 0, 1)
                art_dy[idx[pre]] = 1.5 * ramp_pre[pre]
                art_dy[idx[post]] = 1.5 * ramp_post[post]
        i = j
        tcur = t_end
        if tcur > end:
            break
        # saccade to a new point on the screen
        for _ in range(20):
            amp = float(np.clip(rng.gamma(2.0, 4.0), 1.0, 25.0))
            ang = rng.uniform(0, 2 * np.pi)
            new = pos + amp * np.array([np.cos(ang), np.sin(ang)])
            if abs(new[0]) < 0.92 * half_w_deg and abs(new[1]) < 0.9 * half_h_deg:
                break
        else:
            new = pos * 0.3
            amp = float(np.hypot(*(new - pos)))
        sdur = 0.021 + 0.0022 * amp
        j = int(np.searchsorted(t, tcur + sdur, side="left"))
        idx = np.arange(i, j)
        if idx.size:
            tau = np.clip((t[idx] - tcur) / sdur, 0.0, 1.0)
            s = tau**3 * (10 - 15 * tau + 6 * tau * tau)
            x[idx] = pos[0] + s * (new[0] - pos[0])
            y[idx] = pos[1] + s * (new[1] - pos[1])
            state[idx] = TRUE_SACCADE
        pos = new
        i = j
        tcur += sdur
    return x, y, state, blink, artefact, art_dy


def generate_recording(
    profile: TrackerProfile,
    *,
    duration_s: float,
    seed: int,
    geometry: ScreenGeometry = DEFAULT_SCREEN,
) -> SyntheticRecording:
    """A seeded simulated recording of ``duration_s`` seconds (see module docstring)."""
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    rng = np.random.default_rng(seed)
    n_nom = int(round(duration_s * profile.rate_hz))
    t = np.arange(n_nom) / profile.rate_hz + rng.normal(0, profile.jitter_s, n_nom)
    t = np.maximum.accumulate(t)  # jitter never reorders samples
    t = t[rng.random(n_nom) >= profile.row_drop_prob]
    t = t - t[0] + rng.uniform(0, 1000.0)  # tracker clocks do not start at zero
    n = t.size
    half_w = float(np.degrees(np.arctan(geometry.width_cm / 2 / geometry.distance_cm)))
    half_h = float(np.degrees(np.arctan(geometry.height_cm / 2 / geometry.distance_cm)))
    xd, yd, state, blink, artefact, art_dy = _eye_trajectory(
        rng, t, half_w, half_h, profile.blink_rate_hz
    )
    truth = state.copy()
    truth[blink | artefact] = TRUE_BLINK
    # measurement noise, AR(1) with the stationary SD of the profile x a per-recording factor
    sd = profile.noise_deg * float(np.exp(rng.normal(0, profile.noise_factor_sd)))
    e = rng.normal(0, 1, (n, 2))
    phi = profile.noise_ar
    if phi > 0:
        from scipy.signal import lfilter

        e = lfilter([np.sqrt(1 - phi * phi)], [1, -phi], e, axis=0)
    mx = xd + sd * e[:, 0]
    my = yd + art_dy + sd * e[:, 1]
    true_x, true_y = geometry.deg_to_px(xd, yd)
    x_px, y_px = geometry.deg_to_px(mx, my)
    lost = blink.copy()
    lost |= rng.random(n) < profile.loss_prob
    n_bursts = rng.poisson(profile.burst_rate_hz * duration_s)
    for _ in range(n_bursts):
        b0 = rng.uniform(t[0], t[-1])
        lost |= (t >= b0) & (t < b0 + rng.uniform(*profile.burst_s))
    x_px = np.where(lost, np.nan, x_px)
    y_px = np.where(lost, np.nan, y_px)
    one_eye = ~lost & (rng.random(n) < profile.one_eye_prob)
    left_eye = rng.random(n) < 0.5
    left_valid = ~lost & ~(one_eye & left_eye)
    right_valid = ~lost & ~(one_eye & ~left_eye)
    valid = left_valid & right_valid
    return SyntheticRecording(
        t_s=t,
        x_px=x_px,
        y_px=y_px,
        valid=valid,
        left_valid=left_valid,
        right_valid=right_valid,
        truth=truth,
        true_x_px=np.asarray(true_x),
        true_y_px=np.asarray(true_y),
        profile=profile,
        geometry=geometry,
        seed=seed,
    )
