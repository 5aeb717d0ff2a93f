"""The replay console: the ordinary console (scene, gaze, target, boundary, force,
plots) over a :class:`~app.study.replay.ReplayRuntime`, with a replay panel per
browser: the trial list (study, participant, condition, outcome), a timeline slider,
play/pause and the speed (0.25-4x). It has ports of its own, so a live console and its
runtime are not disturbed by a replay.

Viser runs GUI callbacks in its thread pool; they only call the replay's thread-safe
controls. The slider follows the replay position at the console's panel rate.
"""

from __future__ import annotations

from pathlib import Path

from app.study.replay import SPEEDS, ReplayRuntime, trial_label

SLIDER_TOLERANCE_S = 0.05  # a slider value this close to the position is our own update


class ReplayPanel:
    """One browser's replay controls."""

    def __init__(self, client, replay: ReplayRuntime) -> None:
        self.client = client
        self.replay = replay
        gui = client.gui
        self._labels = {trial_label(r): int(r["id"]) for r in replay.trials}
        current = next(k for k, v in self._labels.items() if v == replay.trial.row["id"])
        with gui.add_folder("Replay (recorded trial, not live)"):
            self.banner = gui.add_markdown(self._banner())
            self.trial = gui.add_dropdown("trial", tuple(self._labels), initial_value=current)
            tr = replay.trial
            self.timeline = gui.add_slider(
                "time s", min=0.0, max=max(tr.duration_s, 0.01), step=0.01, initial_value=0.0
            )
            self.play = gui.add_button("Play / pause")
            self.speed = gui.add_dropdown(
                "speed", tuple(f"{s:g}x" for s in SPEEDS), initial_value="1x"
            )
        self.trial.on_update(self._trial_chosen)
        self.timeline.on_update(self._slider_moved)
        self.play.on_click(lambda ev: self._toggle())
        self.speed.on_update(lambda ev: replay.set_speed(float(self.speed.value.rstrip("x"))))

    def _banner(self) -> str:
        r = self.replay.trial.row
        sim = "SIMULATION " if r["simulated"] else ""
        return f"**{sim}REPLAY** of trial #{r['id']} of study *{r['study']}*"

    def _toggle(self) -> None:
        if self.replay.playing:
            self.replay.pause()
        else:
            self.replay.play()

    def _trial_chosen(self, ev) -> None:
        trial_id = self._labels.get(self.trial.value)
        if trial_id is None or trial_id == self.replay.trial.row["id"]:
            return
        self.replay.select(trial_id)
        self.timeline.max = max(self.replay.trial.duration_s, 0.01)
        self.timeline.value = 0.0
        self.banner.content = self._banner()

    def _slider_moved(self, ev) -> None:
        if ev.client is None:  # our own update from refresh()
            return
        tr = self.replay.trial
        target = tr.start_s + float(self.timeline.value)
        if abs(target - self.replay.position_s()) > SLIDER_TOLERANCE_S:
            self.replay.seek(target)

    def refresh(self, snap) -> None:
        tr = self.replay.trial
        pos = self.replay.position_s() - tr.start_s
        if abs(pos - float(self.timeline.value)) > SLIDER_TOLERANCE_S / 2:
            self.timeline.value = round(min(max(pos, 0.0), self.timeline.max), 2)
        label = next(k for k, v in self._labels.items() if v == tr.row["id"])
        if self.trial.value != label:
            self.trial.value = label


def start_replay_console(folder: str | Path, *, trial_id: int | None, config):
    """A started console replaying the recorded trials of the study in ``folder``."""
    from app.server.console import Console
    from app.system.runtime import scene_model

    replay = ReplayRuntime(folder, trial_id)
    r = replay.trial.row
    console = Console(
        replay,
        config=config,
        owns_runtime=True,
        model_factory=scene_model,
        scene=(r["task"], int(r["seed"] or 0)),
        extra_panel=lambda client: ReplayPanel(client, replay),
    )
    return console.start(), replay
