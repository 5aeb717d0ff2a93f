"""What a console panel says: the headline, the status, the recorder and operator
lines, as markdown from one snapshot (pure functions of it, so tests read them
directly)."""

from __future__ import annotations

import numpy as np

from app.runtime.api import Snapshot
from app.runtime.recorder_process import recorder_status
from app.server.telemetry import plain_fault


def headline_markdown(snap: Snapshot, *, supervisor: bool) -> str:
    """One short line: simulation label, role, e-stop."""
    parts = ["**SIMULATION**"] if snap.simulated else []
    parts.append("supervisor" if supervisor else "observer (read-only)")
    if snap.estop:
        parts.append("**E-STOP**")
    parts.append(f"trial {snap.trial_number} **{snap.trial_state}**")
    return " · ".join(parts)


def status_markdown(snap: Snapshot, *, supervisor: bool) -> str:
    sim = "**SIMULATION** (simulated or fake devices)  \n" if snap.simulated else ""
    synth = " (synthetic intent model)" if snap.intent_model_synthetic else ""
    b = snap.boundary_rendered or {}
    loops = ", ".join(f"{lp.name} {lp.measured_hz:.0f} Hz" for lp in snap.loops) or "-"
    faults = "  \n".join(plain_fault(f) for f in snap.faults) if snap.faults else "none"
    estop = "**E-STOP ACTIVE**  \n" if snap.estop else ""
    force = float(np.linalg.norm(snap.force_device_n))
    return (
        f"{sim}{estop}"
        f"role: **{'supervisor' if supervisor else 'observer (read-only)'}**  \n"
        f"task **{snap.task}**, mode **{snap.mode}**, intent adjustment "
        f"**{'on' if snap.intent_adjusted else 'off'}**  \n"
        f"trial {snap.trial_number}: **{snap.trial_state}**, {snap.trial_elapsed_s:.1f} s, "
        f"attempts {snap.attempts}"
        f"{'' if not snap.failure_reason else ', ' + snap.failure_reason}  \n"
        f"confidence ci {snap.confidence:.2f}, sci {snap.scaled_confidence:+.2f}{synth}  \n"
        f"boundary rendered: S {100 * b.get('bottom_radius_m', 0):.1f} cm, "
        f"H {100 * b.get('height_m', 0):.1f} cm, theta {b.get('wall_angle_deg', 0):.0f} deg  \n"
        f"force {force:.2f} N, guidance gain {snap.guidance_gain:.2f}  \n"
        f"loops: {loops}  \n{recorder_markdown(snap)}**faults**: {faults}"
    )


def recorder_markdown(snap: Snapshot) -> str:
    """The recorder's line (red when it is dead or dropping rows); '' when not recording."""
    line = recorder_status((snap.extra or {}).get("recorder"))
    if line is None:
        return ""
    text, alarm = line
    return f'<span style="color:#e03131">**{text}**</span>  \n' if alarm else f"{text}  \n"


def operator_kind(snap: Snapshot) -> str | None:
    """``"simulated"`` or ``"person"`` (``Snapshot.extra["operator"]``), None if unknown."""
    op = (snap.extra or {}).get("operator")
    if isinstance(op, dict):
        op = op.get("kind")
    return None if op is None else str(op)


def operator_markdown(snap: Snapshot) -> str:
    kind = operator_kind(snap)
    if kind == "person":
        return "operator: **a person** at the operator screen (mouse = gaze)"
    if kind == "simulated":
        return "operator: **simulated** eye and hand"
    return "operator: the devices' own (no browser operator)"


def console_style_html() -> str:
    """The console page's one style rule: the token field (the only text input in a
    form of the panel) shows dots, not the token."""
    return (
        "<style>form input.mantine-TextInput-input "
        "{-webkit-text-security: disc; text-security: disc;}</style>"
    )
