"""The supervisor console's GUI: one panel per connected browser (viser's per-client GUI).

Every browser sees the same live scene; each gets its own panel. A panel is read-only
(observer) until its user enters the supervisor token in it; then its controls are
enabled. Each control sends a :class:`~app.runtime.api.Command` through the runtime's
queue (applied at a tick boundary); a callback never touches controller or simulation
state. Controls show the parameters as *set*; the status shows what is *rendered*.

viser runs GUI callbacks in its thread pool; a panel's callbacks only ``post`` their
work to the thread that owns the GUI (viser's loop, see :mod:`app.server.viser_dispatch`).
Each browser's GUI events are rate-limited (:data:`GUI_EVENTS_PER_S`; beyond it they are
dropped), so an observer's flood cannot queue work for every panel. The E-STOP button
is the exception to both: its callback is a coroutine, which viser runs on its loop at
once, and it submits the e-stop itself -- no thread pool, no queue, no limit. In the
console, a supervisor's E-STOP click does not even reach viser's queue: the browser's
connection gate runs :meth:`ClientPanel.estop_now` as the frame is read
(:mod:`app.server.viser_gate`).
"""

from __future__ import annotations

import secrets
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydantic import ValidationError

from app.runtime.api import (
    CoreUnavailable,
    CountAttempt,
    EStop,
    MarkOutcome,
    ParamSchema,
    ParamsOutOfRange,
    ParamsUpdate,
    Rearm,
    ResetTrial,
    RuntimeHandle,
    SetOperator,
    SetParams,
    Snapshot,
    StartTrial,
    StopTrial,
    TunableParams,
)
from app.server.estop_page import frame_html
from app.server.intent_panel import IntentModelPanel
from app.server.panel_text import (
    console_style_html,
    headline_markdown,
    operator_kind,
    operator_markdown,
    status_markdown,
)
from app.server.rate_limit import TokenBucket

GUI_EVENTS_PER_S = 30.0  # a person drags a slider at the display's rate at most
GUI_EVENT_BURST = 60


@dataclass(frozen=True)
class SliderSpec:
    """A GUI slider for one tunable parameter; ``to_si`` converts the shown unit to SI.
    ``lo``/``hi`` (shown unit) come from the runtime's :class:`ParamSchema`."""

    key: str  # TunableParams field (``d.0`` .. ``d.2`` for the per-axis weights)
    label: str
    lo: float
    hi: float
    step: float
    to_si: float = 1.0  # shown value * to_si = SI value
    folder: str = "Boundary (initial)"


# (key, label, step in the shown unit, shown value * to_si = SI, folder); the range of
# each is the schema's (the controller config's), never written here
_SLIDER_LAYOUT = (
    ("bottom_radius_m", "S bottom radius (cm)", 0.1, 0.01, "Boundary (initial)"),
    ("height_m", "H height (cm)", 0.5, 0.01, "Boundary (initial)"),
    ("wall_angle_deg", "theta wall angle (deg)", 1.0, 1.0, "Boundary (initial)"),
    ("boundary_stiffness_n_per_m", "stiffness (N/m)", 10.0, 1.0, "Boundary (initial)"),
    ("threshold", "threshold t", 0.01, 1.0, "Adjustment"),
    ("max_adjust_bottom_radius_m", "max adj. S (cm)", 0.5, 0.01, "Adjustment"),
    ("max_adjust_height_m", "max adj. H (cm)", 0.5, 0.01, "Adjustment"),
    ("max_adjust_wall_angle_deg", "max adj. theta (deg)", 1.0, 1.0, "Adjustment"),
    ("sigma", "sigma", 0.01, 1.0, "Guidance"),
    ("d.0", "d x", 0.05, 1.0, "Guidance"),
    ("d.1", "d y", 0.05, 1.0, "Guidance"),
    ("d.2", "d z (depth)", 0.05, 1.0, "Guidance"),
    ("guidance_force_cap_n", "force cap (N)", 0.05, 1.0, "Guidance"),
)


def sliders(schema: ParamSchema) -> tuple[SliderSpec, ...]:
    """The panel's sliders with the ranges of ``schema`` (an open bound moves in by one
    step, so the slider's end is an allowed value)."""
    out = []
    for key, label, step, to_si, folder in _SLIDER_LAYOUT:
        r = schema.ranges[key.split(".")[0]]
        lo = r.lo / to_si + (step if r.lo_open else 0.0)
        hi = r.hi / to_si - (step if r.hi_open else 0.0)
        out.append(SliderSpec(key, label, round(lo, 9), round(hi, 9), step, to_si, folder))
    return tuple(out)


def param_value(params: TunableParams, key: str) -> float:
    if key.startswith("d."):
        return float(params.d[int(key[2:])])
    return float(getattr(params, key))


def slider_update(params: TunableParams, spec: SliderSpec, shown: float) -> ParamsUpdate:
    """The ParamsUpdate for a slider moved to ``shown`` (its own unit)."""
    si = round(float(shown) * spec.to_si, 9)
    if spec.key.startswith("d."):
        d = list(params.d)
        d[int(spec.key[2:])] = si
        return ParamsUpdate(d=d)
    return ParamsUpdate(**{spec.key: si})


class History:
    """Last ``seconds`` of (t, ci, sci, |force|) for the plots; thread-safe."""

    def __init__(self, seconds: float = 10.0, rate_hz: float = 30.0) -> None:
        n = int(seconds * rate_hz)
        self._buf = np.full((n, 4), np.nan)
        self._i = 0
        self._n = 0
        self._lock = threading.Lock()

    def add(self, snap: Snapshot) -> None:
        f = float(np.linalg.norm(snap.force_device_n))
        with self._lock:
            self._buf[self._i] = (snap.t_s, snap.confidence, snap.scaled_confidence, f)
            self._i = (self._i + 1) % len(self._buf)
            self._n = min(self._n + 1, len(self._buf))

    def arrays(self) -> np.ndarray:
        with self._lock:
            if self._n < len(self._buf):
                out = self._buf[: self._n].copy()
            else:
                out = np.roll(self._buf, -self._i, axis=0)
        if len(out):
            out[:, 0] -= out[-1, 0]  # seconds before now
        return out


class ClientPanel:
    """The GUI of one browser. Built on connect; ``refresh`` is called at a few Hz."""

    def __init__(
        self,
        client,
        *,
        runtime: RuntimeHandle,
        token: str,
        history: History,
        on_role_change: Callable[[int, bool], None] | None = None,
        post: Callable[[Callable[[], None]], None] | None = None,
        force_plot_max_n: float = 3.3,
        station_page: Callable[[], str | None] | None = None,
    ) -> None:
        """``post(job)`` runs ``job`` on the thread that owns the GUI (default: at once,
        for a stand-in GUI in tests). ``force_plot_max_n``: the force plot's top (the
        haptic device's peak force). ``station_page()``: the e-stop station's page for
        this browser (token included; None: no station), shown to a supervisor."""
        self._station_page = station_page
        self._force_max_n = float(force_plot_max_n)
        self.client = client
        self._post = post if post is not None else (lambda job: job())
        self._rt = runtime
        self._token = token
        self._history = history
        self._on_role_change = on_role_change
        self.supervisor = False
        self._inputs: list = []
        self._sliders: dict[str, tuple[SliderSpec, object]] = {}
        self._last_params = runtime.params()
        self._schema = runtime.param_schema()
        self._events = TokenBucket(GUI_EVENTS_PER_S, GUI_EVENT_BURST)
        self._build()

    # ---- build ----------------------------------------------------------------------

    def _build(self) -> None:
        gui = self.client.gui
        p = self._last_params
        # top: one short line that never wraps (so the controls below do not move) and the
        # e-stop, always in reach; the long status comes after the controls
        self.headline = gui.add_markdown("connecting...")
        with gui.add_folder("Camera (gaze: green ring, target: red cross)"):
            # the image the operator sees, at a readable size whatever the 3D view shows
            self.camera_image = gui.add_image(
                np.zeros((240, 320, 3), dtype=np.uint8), label=None, format="jpeg"
            )
        with gui.add_folder("Safety"):
            # the station's own E-STOP (app.server.estop_page): the browser posts it to
            # the station, past this process; shown once the token is entered
            self.station_frame = gui.add_html("", visible=False)
            self.estop_trial = gui.add_dropdown(
                "e-stop then", ("pause trial", "abort trial"), initial_value="pause trial"
            )
            self.estop_button = b = gui.add_button("E-STOP", disabled=True, color="red")
            b.on_click(self._estop_clicked)
            self._inputs.append(b)
            self._button("Re-arm (trial resumes)", lambda who: Rearm(who=who), color="green")
            self._button(
                "Re-arm and restart the trial", lambda who: Rearm(who=who, trial="restart")
            )
            self._inputs.append(self.estop_trial)
            self.estop_trial.disabled = True
            # shown only while the core process is dead (extra["core"]["alive"] False)
            self.restart_core = gui.add_button(
                "Restart core (comes back e-stopped)", disabled=True, color="orange"
            )
            self.restart_core.visible = False
            self.restart_core.on_click(self._cb(lambda ev: self._restart_core()))
            self._inputs.append(self.restart_core)
        with gui.add_folder("Supervisor"):
            # a form: Enter in the token field submits it (viser has no password input;
            # the field is masked by the console page's style, see console_style_html)
            with gui.add_form(None) as form:
                self.token_box = gui.add_text("token", initial_value="")
                self.login_button = login = gui.add_button("Become supervisor")
            login.on_click(self._cb(lambda ev: self._login()))
            form.on_submit(self._cb(lambda ev: self._login()))
            gui.add_html(console_style_html())
            self.login_msg = gui.add_markdown("read-only until the supervisor token is entered")
        with gui.add_folder("Operator"):
            self.operator_md = gui.add_markdown("operator: ...")
            # one of the two is shown, by who operates now
            self.take_control = self._button(
                "Person takes control (operator screen)",
                lambda who: SetOperator(kind="person", who=who),
            )
            self.hand_back = self._button(
                "Hand back to the simulated operator",
                lambda who: SetOperator(kind="simulated", who=who),
            )
        with gui.add_folder("Trial"):
            for label, make in (
                ("Start trial", lambda who: StartTrial(who=who)),
                ("Stop trial", lambda who: StopTrial(who=who)),
                ("Reset trial", lambda who: ResetTrial(who=who)),
                ("Mark success", lambda who: MarkOutcome(success=True, who=who)),
                ("Mark failure", lambda who: MarkOutcome(success=False, who=who)),
                ("Count attempt", lambda who: CountAttempt(who=who)),
            ):
                self._button(label, make)
        with gui.add_folder("Assistance"):
            self.mode = gui.add_dropdown(
                "mode", ("none", "guidance", "boundary"), initial_value=p.mode, disabled=True
            )
            self.mode.on_update(self._cb(lambda ev: self._set(ev, mode=self.mode.value)))
            self.task = gui.add_dropdown(
                "task", ("grasping", "cutting"), initial_value=p.task, disabled=True
            )
            self.task.on_update(self._cb(lambda ev: self._set(ev, task=self.task.value)))
            self.intent = gui.add_checkbox(
                "intent adjustment", initial_value=p.intent_adjusted, disabled=True
            )
            self.intent.on_update(
                self._cb(lambda ev: self._set(ev, intent_adjusted=self.intent.value))
            )
            self._presets = {pr.label: pr for pr in self._schema.presets()}
            self.preset = gui.add_dropdown(
                "preset", ("(choose)", *self._presets), initial_value="(choose)", disabled=True
            )
            self.preset.on_update(self._cb(self._preset_chosen))
            self._inputs += [self.mode, self.task, self.intent, self.preset]
        with gui.add_folder("Intent model"):
            self.intent_model = IntentModelPanel(gui, self._rt)
            self.intent_model.upload.on_upload(self._cb(self._model_uploaded))
            self._inputs.append(self.intent_model.upload)
        folders: dict[str, object] = {}
        for spec in sliders(self._schema):
            if spec.folder not in folders:
                folders[spec.folder] = gui.add_folder(spec.folder)
            with folders[spec.folder]:
                s = gui.add_slider(
                    spec.label,
                    min=float(spec.lo),
                    max=float(spec.hi),
                    step=float(spec.step),
                    initial_value=float(round(param_value(p, spec.key) / spec.to_si, 6)),
                    disabled=True,
                )
            s.on_update(self._cb(lambda ev, spec=spec, s=s: self._slider_moved(ev, spec, s)))
            self._sliders[spec.key] = (spec, s)
            self._inputs.append(s)
        with gui.add_folder("Status"):
            self.status = gui.add_markdown("connecting...")
        with gui.add_folder("Plots (last 10 s)"):
            import viser.uplot as up

            x = np.zeros(2)
            self.plot_ci = gui.add_uplot(
                data=(x, x, x),
                series=(
                    up.Series(label="t (s)"),
                    up.Series(label="ci", stroke="#34c759", width=2),
                    up.Series(label="sci", stroke="#ff9500", width=2),
                ),
                scales={"x": up.Scale(time=False), "y": up.Scale(range=(-1.0, 1.0))},
                title="confidence",
                aspect=2.0,
            )
            self.plot_f = gui.add_uplot(
                data=(x, x),
                series=(
                    up.Series(label="t (s)"),
                    up.Series(label="|F| (N)", stroke="#007aff", width=2),
                ),
                # up to the device's peak: every force it can render shows
                scales={"x": up.Scale(time=False), "y": up.Scale(range=(0.0, self._force_max_n))},
                title=f"force on the hand (0-{self._force_max_n:g} N, the device's peak)",
                aspect=2.0,
            )

    def _cb(self, fn: Callable[[object], None]) -> Callable[[object], None]:
        """A viser callback that hands its work to the GUI's own thread (dropped when this
        browser is over its rate of GUI events)."""
        return lambda ev: self._post(lambda: fn(ev)) if self._events.take() else None

    async def _estop_clicked(self, ev) -> None:
        # a coroutine: viser awaits it on its loop, never queued behind the thread pool
        # (the path when the console's connection gate does not run the click itself)
        self.estop_now()

    def estop_now(self) -> None:
        """The E-STOP click, as the supervisor (on the GUI's thread): submitted at once.
        The console's connection gate calls it as the click's frame is read."""
        if self.supervisor:
            trial = self.estop_trial.value.split()[0]
            try:
                self._rt.submit(EStop(who=self._who(), trial=trial))
            except CoreUnavailable as exc:  # a dead core renders no force already
                self.login_msg.content = f"**not sent**: {exc.reason}"

    def _button(self, label: str, make, color: str | None = None):
        b = self.client.gui.add_button(label, disabled=True, color=color)
        b.on_click(self._cb(lambda ev: self._send(make(self._who()))))
        self._inputs.append(b)
        return b

    # ---- roles ----------------------------------------------------------------------

    def _who(self) -> str:
        return f"viser:client{self.client.client_id}"

    def _login(self) -> None:
        ok = secrets.compare_digest(self.token_box.value.strip(), self._token)
        self.token_box.value = ""
        self.set_supervisor(ok)
        self.login_msg.content = "supervisor" if ok else "**token refused**: read-only"
        # once in, the token row is only clutter
        self.token_box.visible = self.login_button.visible = not ok

    def set_supervisor(self, ok: bool) -> None:
        self.supervisor = ok
        for h in self._inputs:
            h.disabled = not ok
        url = self._station_page() if ok and self._station_page is not None else None
        self.station_frame.content = frame_html(url) if url is not None else ""
        self.station_frame.visible = url is not None
        if self._on_role_change is not None:
            self._on_role_change(self.client.client_id, ok)

    # ---- commands -------------------------------------------------------------------

    def _send(self, command) -> None:
        if not self.supervisor:  # disabled controls can still be spoofed by a client
            return
        try:
            self._rt.submit(command)
        except CoreUnavailable as exc:  # the status already says the core is dead
            self.login_msg.content = f"**not sent**: {exc.reason}"

    def _restart_core(self) -> None:
        if not self.supervisor:
            return
        self.restart_core.disabled = True  # one restart at a time from this panel

        def run() -> None:  # seconds (a new process): not on the GUI's thread
            try:
                self._rt.restart()
                msg = "core restarted: **e-stopped**, re-arm to go on"
            except RuntimeError as exc:
                msg = f"**core restart failed**: {exc}"
            self._post(lambda: setattr(self.login_msg, "content", msg))
            self._post(lambda: setattr(self.restart_core, "disabled", not self.supervisor))

        threading.Thread(target=run, name="gazeguide-core-restart", daemon=True).start()

    def _set(self, ev, **changes) -> None:
        if ev.client is None:  # our own programmatic sync, not a user action
            return
        self._send_update(lambda params: ParamsUpdate(**changes))

    def _slider_moved(self, ev, spec: SliderSpec, handle) -> None:
        if ev.client is None:
            return
        self._send_update(lambda params: slider_update(params, spec, handle.value))

    def _send_update(self, make: Callable[[TunableParams], ParamsUpdate]) -> None:
        """Send the update ``make(params)`` as the supervisor, or undo the control's move
        (an observer, or a value the schema refuses)."""
        params = self._rt.params()
        if not self.supervisor:
            self._sync(params, force=True)
            return
        try:
            update = make(params)
            self._last_params = self._schema.apply(params, update)
        except (ValidationError, ParamsOutOfRange, ValueError):
            self._sync(params, force=True)
            return
        self._send(SetParams(update=update, who=self._who()))

    def _model_uploaded(self, ev) -> None:
        f = ev.target.value
        self.intent_model.load(f.name, f.content, supervisor=self.supervisor, who=self._who())

    def _preset_chosen(self, ev) -> None:
        if ev.client is None or self.preset.value not in self._presets:
            return
        update = self._presets[self.preset.value].update()
        self._send_update(lambda params: update)

    # ---- refresh --------------------------------------------------------------------

    def _sync(self, params: TunableParams, *, force: bool = False) -> None:
        """Show ``params`` in the controls when they changed elsewhere (API, another
        supervisor) or when an observer's change must be undone."""
        if not force and params == self._last_params:
            return
        self._last_params = params
        for spec, s in self._sliders.values():
            s.value = round(param_value(params, spec.key) / spec.to_si, 6)
        self.mode.value = params.mode
        self.task.value = params.task
        self.intent.value = params.intent_adjusted

    def set_camera_image(self, image_rgb: np.ndarray) -> None:
        """The camera image with the gaze and target drawn on (viser's loop thread)."""
        self.camera_image.image = image_rgb

    def refresh(self, snap: Snapshot) -> None:
        self.headline.content = headline_markdown(snap, supervisor=self.supervisor)
        self.status.content = status_markdown(snap, supervisor=self.supervisor)
        self.operator_md.content = operator_markdown(snap)
        self.intent_model.refresh(snap)
        kind = operator_kind(snap)
        self.take_control.visible = kind == "simulated"
        self.hand_back.visible = kind == "person"
        core = (snap.extra or {}).get("core")
        self.restart_core.visible = isinstance(core, dict) and core.get("alive") is False
        self._sync(self._rt.params())
        h = self._history.arrays()
        if len(h) >= 2:
            self.plot_ci.data = (h[:, 0], h[:, 1], h[:, 2])
            self.plot_f.data = (h[:, 0], h[:, 3])
