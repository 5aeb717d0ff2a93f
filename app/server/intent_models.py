"""Checking an intent model file before it goes to the core: shared by ``PUT
/api/intent/model`` and the console panel's upload, so both refuse the same files with
the same messages."""

from __future__ import annotations

from app.controller.intent_model import IntentModel, IntentModelError

MAX_MODEL_BYTES = 1_000_000


class ModelRefused(ValueError):
    """A model file cannot become the active model. ``status`` is the HTTP answer:
    413 too large, 422 not a valid model file, 409 valid but not for this gaze stream."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


def check_model_for_runtime(
    text: bytes | str, info: dict, *, resample: bool = False
) -> IntentModel:
    """Parse ``text`` and check it against the core's gaze stream (``info`` as from
    :func:`app.runtime.api.intent_model_info`). The runtime does not resample live
    gaze, so another rate is refused even with ``resample`` (with a message that says
    what to do instead)."""
    if len(text) > MAX_MODEL_BYTES:
        raise ModelRefused(413, f"model file larger than {MAX_MODEL_BYTES} bytes")
    try:
        model = IntentModel.from_json(text)
    except IntentModelError as exc:
        raise ModelRefused(422, str(exc)) from None
    rate, unit = info.get("gaze_rate_hz"), info.get("gaze_unit")
    if rate is None or unit is None:
        return model
    try:
        model.ensure_compatible(float(rate), str(unit), resample=resample)
    except IntentModelError as exc:
        raise ModelRefused(409, str(exc)) from None
    if not model.rate_matches(float(rate)):
        raise ModelRefused(
            409,
            f"the runtime cannot resample live gaze ({float(rate):g} Hz) to the model's "
            f"{model.rate_hz:g} Hz; retrain at {float(rate):g} Hz (recordings at another "
            "rate can be resampled offline: gazeguide intent train --resample HZ)",
        )
    return model


def model_summary_markdown(info: dict) -> str:
    """The active model for the console panel (synthetic models say so first)."""
    if not info.get("name") and info.get("rate_hz") is None:
        synth = "**SYNTHETIC**" if info.get("synthetic") else "not reported"
        return f"intent model: {synth}"
    synth = info.get("synthetic")
    kind = "**SYNTHETIC** (simulated data)" if synth else ("recorded data" if synth is False
                                                          else "data: not stated")  # fmt: skip
    auc = info.get("cv_auc")
    auc_text = "not measured" if auc is None else f"{auc:.3f}"
    rate = info.get("rate_hz")
    lines = [
        f"intent model: **{info.get('name') or '?'}**",
        f"{kind}, {'?' if rate is None else f'{rate:g}'} Hz, {info.get('unit') or '?'}, "
        f"CV AUC {auc_text}",
    ]
    if info.get("error"):
        lines.append(f"last load refused: {info['error']}")
    return "  \n".join(lines)
