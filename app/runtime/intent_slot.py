"""The core's record of its active intent model, and the swap a
:class:`~app.runtime.api.SetIntentModel` command asks for.

The gaze pipeline parses the file and builds a new tracker for it (refusing a model for
another gaze rate or unit: the old model stays); this slot keeps what the snapshot
reports in ``extra["intent_model"]`` (see :func:`app.runtime.api.intent_model_info`).
"""

from __future__ import annotations

from app.runtime.api import SetIntentModel
from app.runtime.ports import GazePort


class IntentModelSlot:
    """``info`` is a new dict after every change (snapshots share it, never mutate it)."""

    def __init__(self, pipeline: GazePort, *, synthetic: bool) -> None:
        self._pipe = pipeline
        info = dict(pipeline.intent_model_info())
        if synthetic:  # the builder knows the default is fitted to the simulated eye
            info["synthetic"] = True
        self.info: dict = {**info, "generation": 0, "error": None, "loaded_by": None}

    @property
    def synthetic(self) -> bool:
        return self.info.get("synthetic") is True

    def apply(self, cmd: SetIntentModel) -> tuple[str, str, str]:
        """Swap the model (or record why not); returns the event (kind, who, detail)."""
        generation = int(self.info["generation"]) + 1
        try:
            info = dict(self._pipe.set_intent_model(cmd.model_json))
        except ValueError as exc:  # IntentModelError and the tracker's own checks
            self.info = {**self.info, "generation": generation, "error": str(exc)}
            return "intent_model_refused", cmd.who, f"{cmd.name}: {exc}"
        self.info = {
            **info,
            "name": cmd.name,
            "generation": generation,
            "error": None,
            "loaded_by": cmd.who,
        }
        synth = "synthetic" if self.synthetic else "not synthetic"
        return "intent_model", cmd.who, f"{cmd.name} ({synth}, {info.get('rate_hz')} Hz)"
