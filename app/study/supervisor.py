"""The supervisor stepping through a study in the console: which participant, condition
and trial run next, how far the study is, and the commands that run it (start the next
trial with its condition and scene seed, mark the outcome, count attempts, abort).

:class:`StudySession` holds the logic (no GUI): every command goes through the
runtime's command queue like any client's, and the runtime's recorder writes the trial
into its planned row of ``runs/<study>/study.sqlite`` (``StartTrial.study_trial_id``).
:class:`StudyPanel` is its viser panel; only a supervisor's clicks act.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.runtime.api import (
    CountAttempt,
    MarkOutcome,
    ParamsUpdate,
    SetParams,
    StartTrial,
    StopTrial,
)
from app.runtime.study_index import StudyIndex, study_dir
from app.study.config import StudyConfig
from app.study.protocol import Condition
from app.study.study import open_study_index


class StudySession:
    """One study run from a console (see module docstring)."""

    def __init__(
        self, cfg: StudyConfig, runtime, *, runs_dir: str | Path = "runs", simulated: bool
    ) -> None:
        self.cfg = cfg
        self.runtime = runtime
        self.simulated = simulated
        open_study_index(cfg, runs_dir, simulated=simulated).close()
        self.folder = study_dir(runs_dir, cfg.name)
        self.current: dict | None = None

    def rows(self) -> list[dict]:
        with StudyIndex(self.folder, study=self.cfg.name) as idx:
            return idx.trials("position IS NOT NULL")

    def next_trial(self) -> dict | None:
        """The first planned trial (schedule order) that is not complete."""
        return next((r for r in self.rows() if not r["complete"]), None)

    def progress(self) -> dict[str, Any]:
        rows = self.rows()
        done = [r for r in rows if r["complete"]]
        return {
            "done": len(done),
            "total": len(rows),
            "aborted": sum(r["outcome"] == "aborted" for r in done),
            "participants_done": sum(
                all(r["complete"] for r in rows if r["participant"] == p)
                for p in self.cfg.participant_ids
            ),
        }

    # ---- commands (the supervisor's) ----------------------------------------------------
    def start_next(self, who: str) -> dict:
        """Set the next trial's condition and start it on its scene seed."""
        snap = self.runtime.snapshot()
        if snap.trial_state == "running":
            raise RuntimeError("a trial is running: mark its outcome or abort it first")
        row = self.next_trial()
        if row is None:
            raise RuntimeError("the study is complete")
        if row["task"] != snap.task:
            raise RuntimeError(
                f"the next trial is {row['task']}; this console runs {snap.task}: start it "
                f"with --task {row['task']} to go on"
            )
        update = ParamsUpdate(mode=row["assistance"], intent_adjusted=bool(row["intent_adjusted"]))
        self.runtime.submit(SetParams(update, who=who))
        self.runtime.submit(StartTrial(who=who, seed=row["seed"], study_trial_id=row["id"]))
        self.current = row
        return row

    def mark(self, success: bool, who: str, reason: str | None = None) -> None:
        self.runtime.submit(MarkOutcome(success=success, reason=reason, who=who))

    def count_attempt(self, who: str) -> None:
        self.runtime.submit(CountAttempt(who=who))

    def abort(self, who: str) -> None:
        """Stop the running trial: it is stored as aborted (out of the statistics)."""
        self.runtime.submit(StopTrial(who=who))

    # ---- view -------------------------------------------------------------------------
    def status_markdown(self, snap) -> str:
        p = self.progress()
        sim = "SIMULATION · " if self.simulated else ""
        lines = [
            f"**{sim}study {self.cfg.name}**: {p['done']} / {p['total']} trials complete "
            f"({p['aborted']} aborted), {p['participants_done']} / "
            f"{len(self.cfg.participant_ids)} participants done",
        ]
        cur = self.current
        if cur is not None and snap.trial_state == "running":
            lines.append(f"running: {_describe(cur, self.cfg)}; attempts {snap.attempts}")
        nxt = self.next_trial()
        if nxt is None:
            lines.append("the study is complete: write its report")
        elif cur is None or snap.trial_state != "running" or nxt["id"] != cur["id"]:
            lines.append(f"next: {_describe(nxt, self.cfg)}")
        return "  \n".join(lines)


def _describe(row: dict, cfg: StudyConfig) -> str:
    c = Condition(row["task"], row["assistance"], bool(row["intent_adjusted"]))
    n = cfg.trials_per_condition
    return (
        f"participant **{row['participant']}**, {c.task}, {c.label}, trial "
        f"{row['trial_index'] + 1} of {n} (#{row['position'] + 1} of their sequence)"
    )


class StudyPanel:
    """A browser's study panel; ``is_supervisor()`` says whether its clicks may act."""

    def __init__(self, client, session: StudySession, is_supervisor: Callable[[], bool]):
        self.session = session
        self._is_supervisor = is_supervisor
        self._who = f"viser:client{client.client_id}"
        self._buttons: list = []
        self._shown = ""
        gui = client.gui
        with gui.add_folder("Study"):
            self.status = gui.add_markdown("study: ...")
            self.message = gui.add_markdown("")
            self.report = gui.add_markdown("")  # the study's report, once written
            for label, fn in (
                ("Start next trial", lambda: session.start_next(self._who)),
                ("Mark success", lambda: session.mark(True, self._who)),
                ("Mark failure", lambda: session.mark(False, self._who)),
                ("Count attempt", lambda: session.count_attempt(self._who)),
                ("Abort trial", lambda: session.abort(self._who)),
                ("Write and show report", self._write_report),
            ):
                b = gui.add_button(label, disabled=True)
                b.on_click(lambda ev, fn=fn: self._act(fn))
                self._buttons.append(b)

    def _act(self, fn: Callable[[], object]) -> None:
        if not self._is_supervisor():
            self.message.content = "supervisor only: enter the token below"
            return
        self.message.content = ""  # before: what the action says stays shown
        try:
            fn()
        except (RuntimeError, ValueError) as exc:
            self.message.content = f"**{exc}**"

    def _write_report(self) -> None:
        from app.study.html_report import write_html_report
        from app.study.report import build_report, report_markdown

        out = self.session.folder / "report" / "report.html"
        report = build_report(self.session.folder)
        write_html_report(report, out, folder=self.session.folder)
        self.report.content = report_markdown(report)
        self.message.content = f"report written: `{out}` (with its interval plots)"

    def refresh(self, snap) -> None:
        text = self.session.status_markdown(snap)
        if text != self._shown:  # an unchanged panel is not re-sent (no re-layout)
            self.status.content = self._shown = text
        enabled = self._is_supervisor()
        for b in self._buttons:
            if b.disabled == enabled:
                b.disabled = not enabled
