"""The console panel's "Intent model" folder: which model is active (synthetic or not,
rate, unit, cross-validated AUC) and, for the supervisor, loading a model file. A file
is checked exactly as ``PUT /api/intent/model`` checks it
(:func:`app.server.intent_models.check_model_for_runtime`) and then sent to the core as a
:class:`~app.runtime.api.SetIntentModel` command; the panel never touches the core."""

from __future__ import annotations

from app.runtime.api import RuntimeHandle, SetIntentModel, Snapshot, intent_model_info
from app.server.intent_models import ModelRefused, check_model_for_runtime, model_summary_markdown


class IntentModelPanel:
    """Built inside a viser GUI folder; ``upload`` is disabled until the panel's user is
    the supervisor (the console enables it with its other inputs)."""

    def __init__(self, gui, runtime: RuntimeHandle) -> None:
        self._rt = runtime
        self.info_md = gui.add_markdown("intent model: ...")
        self.upload = gui.add_upload_button(
            "Load model file (.json)", disabled=True, mime_type="application/json"
        )
        self.message_md = gui.add_markdown("")
        self._shown = ""

    def load(self, name: str, content: bytes, *, supervisor: bool, who: str) -> bool:
        """Check ``content`` and queue it; the message says what happened."""
        if not supervisor:  # a disabled control can still be spoofed by a client
            self.message_md.content = "only the supervisor may load a model"
            return False
        try:
            check_model_for_runtime(content, intent_model_info(self._rt.snapshot()))
            text = content.decode("utf-8")
        except (ModelRefused, UnicodeDecodeError) as exc:
            self.message_md.content = f"**{name} refused**: {exc}"
            return False
        self._rt.submit(SetIntentModel(model_json=text, name=name, who=who))
        self.message_md.content = f"{name}: sent to the core"
        return True

    def refresh(self, snap: Snapshot) -> None:
        text = model_summary_markdown(intent_model_info(snap))
        if text != self._shown:  # markdown updates go to every browser: only on change
            self.info_md.content = text
            self._shown = text
