"""The console process: viser scene + per-client GUI, and the FastAPI server.

Threads (all started by :meth:`Console.start`, all stopped by :meth:`Console.close`):

- viser's own web server and event loop (scene, GUI; port ``viser_port``). It is the
  only thread that changes the scene or a GUI panel: every other thread posts a job to
  it (:class:`~app.server.viser_dispatch.ViserDispatcher`; viser's message buffer is not
  safe to push from several threads, see that module). GUI callbacks, which viser runs
  in its thread pool, post too;
- uvicorn serving the FastAPI app (port ``api_port``);
- the poller (``poll_hz``, default 250 Hz): reads the runtime's snapshot (cheap: the same
  object until the runtime writes a new one) and, on a new one, pokes the telemetry
  stream and pushes the gaze ray at once when the gaze moved; the full frame (bodies,
  boundary, force, markers) at ``publish_hz``; panel text and plots at ``panel_hz``;
- the camera loop (``camera_hz``): takes the runtime's camera image, or renders the
  mirror's camera when the runtime gives none, draws the gaze on it and hands it to
  the scene and the operator screen.

``close()`` is bounded (about 2 s at most) and idempotent; the ports are free afterwards.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import threading
import time
import weakref
from collections.abc import Callable

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from app.runtime.api import RuntimeHandle, Snapshot  # noqa: E402
from app.server import heap  # noqa: E402
from app.server.console_config import ConsoleConfig  # noqa: E402
from app.server.console_station import ConsoleStation  # noqa: E402
from app.server.guard import STRONG_TOKEN_CHARS, url_host  # noqa: E402
from app.server.initial_view import initial_view_m  # noqa: E402
from app.server.priority import raise_priority, restore_priority  # noqa: E402
from app.server.viser_gate import ViserGates  # noqa: E402

log = logging.getLogger(__name__)


SceneKey = tuple
ModelFactory = Callable[[SceneKey], object]


class Console:
    """Serves one runtime to browsers. ``owns_runtime``: close it in :meth:`close`."""

    def __init__(
        self,
        runtime: RuntimeHandle,
        *,
        config: ConsoleConfig | None = None,
        owns_runtime: bool = True,
        scene: tuple[str, int] | None = None,
        model_factory: ModelFactory | None = None,
        extra_panel: Callable[[object], object] | None = None,
        intent_collection: object | None = None,
    ) -> None:
        """``scene`` = (task, seed) of the simulation the runtime runs, for the mirror when
        the snapshots do not say (``extra["scene_seed"]``). ``model_factory(key)``: the
        MjModel of the scene ``key`` = (task, seed) to mirror (the composition root
        passes the simulation's; None: no mirrored scene). ``extra_panel(client)`` adds
        a panel of its own above each browser's console panel (e.g. replay controls),
        built on viser's loop thread; its ``refresh(snap)``, if any, runs with the others.
        ``intent_collection``: the collection page's settings (see ``create_app``)."""
        self.runtime = runtime
        self.config = config = config if config is not None else ConsoleConfig()
        self.token = config.token or secrets.token_urlsafe(12)
        self.operator_token = config.operator_token or secrets.token_urlsafe(12)
        self._owns_runtime = owns_runtime
        self._model_factory = model_factory
        self._scene = scene
        self._stop = threading.Event()
        self._closed = False
        self._close_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._panels: dict[int, object] = {}
        self._extra_panel = extra_panel
        self._intent_collection = intent_collection
        self._extra_panels: dict[int, object] = {}
        self._panels_lock = threading.Lock()
        self._camera_lock = threading.Lock()
        self._camera_frame: tuple[float, np.ndarray] | None = None
        self.viser_server = None
        self.estop = ConsoleStation(config, runtime, self.token)
        self.priority = None  # PriorityResult, once started
        self.dispatch = None  # ViserDispatcher, once viser runs
        self.gates = None  # ViserGates: each browser's connection, before viser reads it
        self._app = None
        self._uvicorn = None
        self.mirror = None
        self._mirror_key = None
        self.frames_published = 0
        self.gaze_updates = 0

    # ---- lifecycle ------------------------------------------------------------------

    def start(self) -> Console:
        import viser

        from app.server.console_gui import History
        from app.server.viser_dispatch import ViserDispatcher

        # before the big buffers come: image-sized blocks always go back (app.server.heap)
        heap.fix_malloc_thresholds()
        cfg = self.config
        # more CPU weight for the supervisor's e-stop on a loaded machine (every thread;
        # those started below inherit it); refused -> a warning, and the status says so
        self.priority = raise_priority(cfg.nice) if cfg.nice is not None else None
        self.estop.start()  # first: it listens while the rest starts
        for flag, chosen in (("--token", cfg.token), ("--operator-token", cfg.operator_token)):
            if chosen is not None and len(chosen) < STRONG_TOKEN_CHARS:
                log.warning(
                    "%s has %d characters: a right token is never locked out, so only its "
                    "length stops guessing; use %d random characters or more (the default)",
                    flag, len(chosen), STRONG_TOKEN_CHARS,
                )  # fmt: skip
        self.history = History(seconds=10.0, rate_hz=cfg.publish_hz)
        self.viser_server = viser.ViserServer(
            host=cfg.host, port=cfg.viser_port, label="gazeguide console", verbose=False
        )
        got = self.viser_server.get_port()
        if cfg.viser_port != 0 and got != cfg.viser_port:
            # viser moves on to the next free port by itself; a console where nobody
            # expects it is worse than a clear refusal
            self.viser_server.stop()
            self.viser_server = None
            raise RuntimeError(
                f"the console port {cfg.viser_port} is busy (viser would have moved to "
                f"{got}): stop what listens there or choose another port"
            )
        self.dispatch = ViserDispatcher(self.viser_server.get_event_loop())
        self.gates = ViserGates(
            self.viser_server,
            cfg.host,
            messages_per_s=cfg.viser_messages_per_s,
            burst=cfg.viser_message_burst,
        )
        self.gates.install()
        self.viser_server.on_client_connect(self._client_connected)
        self.viser_server.on_client_disconnect(self._client_disconnected)
        self._ensure_mirror(self.runtime.snapshot(), wait=True)
        self._start_api()
        for name, target in (
            ("console-publish", self._publish_loop),
            ("console-camera", self._camera_loop),
        ):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        try:
            self.estop.wait_listening()
        except RuntimeError:
            self.close()
            raise
        # the start-up heap is never garbage: later collections skip it (app.server.heap)
        heap.freeze_startup_heap()
        return self

    @property
    def station(self):
        """The e-stop station's process handle (EStopStation; None: off)."""
        return self.estop.station

    def station_page_url(self, client_id: int | None = None) -> str | None:
        """The station's page with the token, as viser client ``client_id``'s browser
        reaches it (None: no station)."""
        known = client_id is not None and self.gates is not None
        return self.estop.page_url(self.gates.host_header(client_id) if known else None)

    def _start_api(self) -> None:
        import uvicorn

        from app.server.http_api import create_app, server_config

        app = create_app(
            token=self.token,
            operator_token=self.operator_token,
            runtime=self.runtime,
            viser_url=self.viser_url,
            camera=self.camera_frame,
            project=self._project,
            stream_poll_s=0.05,  # a fallback: the poller pokes on every new snapshot
            host=self.config.host,
            intent_collection=self._intent_collection,
            console_priority=self.priority.to_json() if self.priority else None,
            estop_station=self.estop.info,
        )
        self._app = app
        config = server_config(app, host=self.config.host, port=self.config.api_port)
        self._uvicorn = uvicorn.Server(config)
        t = threading.Thread(target=self._uvicorn.run, name="console-api", daemon=True)
        t.start()
        self._threads.append(t)
        t_end = time.monotonic() + 10.0
        while not self._uvicorn.started:
            if not t.is_alive() or time.monotonic() > t_end:
                self.close()
                raise RuntimeError(
                    f"the API server did not start on {self.config.host}:{self.config.api_port}"
                    " (port in use?)"
                )
            time.sleep(0.02)

    def close(self) -> None:
        """Stop everything; bounded, idempotent, safe from any thread."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._uvicorn is not None:
            self._uvicorn.should_exit = True
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=1.5)
        if self.gates is not None:
            self.gates.close_all()
        if self.dispatch is not None:
            with contextlib.suppress(Exception):  # one loop pass: frames read are handled
                self.dispatch.call(lambda: None, timeout_s=1.0)
            self.dispatch.close()
        if self.viser_server is not None:
            try:
                self.viser_server.stop()
            except Exception:  # a half-started server must not block shutdown
                log.exception("viser stop failed")
        self.estop.close()
        if self._owns_runtime:
            self.runtime.close()
        heap.release_startup_heap()  # a process that goes on (tests) collects as before
        restore_priority(self.priority)

    def __enter__(self) -> Console:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- addresses ------------------------------------------------------------------

    @property
    def viser_port(self) -> int:
        return self.viser_server.get_port() if self.viser_server else self.config.viser_port

    @property
    def api_port(self) -> int:
        if self._uvicorn is not None and self._uvicorn.servers:
            return self._uvicorn.servers[0].sockets[0].getsockname()[1]
        return self.config.api_port

    @property
    def viser_url(self) -> str:
        return f"http://{url_host(self.config.host)}:{self.viser_port}"

    @property
    def api_url(self) -> str:
        return f"http://{url_host(self.config.host)}:{self.api_port}"

    def urls(self) -> dict[str, str]:
        out = {
            "console": self.viser_url,
            "operator": f"{self.api_url}/operator?token={self.operator_token}",
            "operator_view_only": f"{self.api_url}/operator",
            "api_docs": f"{self.api_url}/docs",
            "status": f"{self.api_url}/api/status",
        }
        if self.station is not None:
            out["estop"] = self.station.info()["url"]
            out["estop_page"] = self.station_page_url() or ""
        return out

    # ---- clients --------------------------------------------------------------------

    def _client_connected(self, client) -> None:
        # viser calls this in its thread pool: the panel is built on the loop thread
        if self.gates.allowed(client.client_id):  # else: closed (Origin, connection rate)
            self.dispatch.post(lambda: self._add_panel(client))

    def _add_panel(self, client) -> None:
        from app.server.console_gui import ClientPanel

        if self._extra_panel is not None:
            extra = self._extra_panel(client)
            with self._panels_lock:
                self._extra_panels[client.client_id] = extra
        panel = ClientPanel(
            client,
            runtime=self.runtime,
            token=self.token,
            history=self.history,
            post=self.dispatch.post,
            force_plot_max_n=self.config.force_plot_max_n,
            on_role_change=self._role_changed,
            station_page=lambda: self.station_page_url(client.client_id),
        )
        with self._panels_lock:
            self._panels[client.client_id] = panel
        panel.refresh(self.runtime.snapshot())

    def _role_changed(self, client_id: int, supervisor: bool) -> None:
        # a supervisor's E-STOP click is run by its connection's gate as it is read
        panel = self.panels().get(client_id)
        if supervisor and panel is not None:
            self.gates.watch_button(client_id, panel.estop_button, panel.estop_now)
        else:
            self.gates.unwatch(client_id)

    def _set_initial_view(self) -> None:
        """Start every browser's view on the workspace the scene camera watches (see
        :func:`app.server.initial_view.initial_view_m`)."""
        cam = None if self.mirror is None else self.mirror.camera()
        if cam is None:
            return
        position, look_at = initial_view_m(cam.T_world_camera)
        ic = self.viser_server.initial_camera
        ic.position = position
        ic.look_at = look_at
        ic.up = (0.0, 0.0, 1.0)

    def _client_disconnected(self, client) -> None:
        # posted, so it lands after a pending _add_panel of the same client; holds the
        # client weakly: its cycles go at the collection that follows (app.server.heap)
        cid, gone, loop = client.client_id, weakref.ref(client), self.dispatch.loop

        def drop() -> None:
            with self._panels_lock:
                self._panels.pop(cid, None)
                self._extra_panels.pop(cid, None)
            heap.collect_departed(gone, loop.call_later)

        self.dispatch.post(drop)

    def _live_panels(self) -> tuple[list, list]:
        """(extra panels, console panels) of the browsers still connected (on viser's
        loop). viser closes a connection's buffer before its disconnect callback, whose
        ``drop`` job comes later still: a refresh or a camera image in between would
        queue updates on the closed connection (viser warns, and they are never sent).
        viser leaves its client list in the same loop step as it closes the buffer, so
        checking it here is exact; the panels of a client that left are dropped too."""
        live = self.viser_server.get_clients() if self.viser_server is not None else {}
        with self._panels_lock:
            for cid in [c for c in self._panels if c not in live]:
                self._panels.pop(cid, None)
            for cid in [c for c in self._extra_panels if c not in live]:
                self._extra_panels.pop(cid, None)
            return list(self._extra_panels.values()), list(self._panels.values())

    def _refresh_panels(self, snap: Snapshot) -> None:
        extras, panels = self._live_panels()
        extras = [p for p in extras if hasattr(p, "refresh")]
        for panel in [*extras, *panels]:
            try:
                panel.refresh(snap)
            except Exception:  # one browser's panel must not stop the others
                log.exception("panel refresh failed")

    def panels(self) -> dict[int, object]:
        with self._panels_lock:
            return dict(self._panels)

    # ---- loops ----------------------------------------------------------------------

    def _ensure_mirror(self, snap: Snapshot, *, wait: bool = False) -> None:
        """(Re)build the mirror for the snapshot's scene (at start, and whenever the
        scene changes, e.g. a new ``extra["scene_seed"]`` on StartTrial/ResetTrial).
        The model is built here; the scene nodes on viser's loop thread."""
        self._mirror_key = self._scene_key(snap)  # also on failure: no retry storm
        if self._model_factory is None:
            return
        try:
            model = self._model_factory(self._mirror_key)
        except Exception:
            log.exception("cannot build the scene model; the scene shows no robot")
            return
        size = tuple((snap.extra or {}).get("camera_size_px", (640, 480)))

        def build() -> None:
            from app.server.scene_mirror import SceneMirror

            if self.mirror is not None:
                # no job may touch the old mirror's handles once reset removed them (nor
                # after a failed rebuild): the camera image found a removed frustum
                self.mirror = None
                self.viser_server.scene.reset()
            self.mirror = SceneMirror(self.viser_server, model, camera_size_px=size)
            self._set_initial_view()
            self.mirror.update(snap)

        if wait:
            self.dispatch.call(build)
        else:
            self.dispatch.post(build, key="mirror")

    def _scene_key(self, snap: Snapshot) -> SceneKey:
        extra = snap.extra or {}
        if "scene_seed" in extra:
            return (snap.task, int(extra["scene_seed"]))
        if self._scene is not None:
            return tuple(self._scene)
        return (snap.task, 0)

    def _publish_loop(self) -> None:
        """The poller: one thread decides what to show; viser's loop shows it."""
        cfg = self.config
        poll_s = 1.0 / cfg.poll_hz
        frame_s = 1.0 / cfg.publish_hz
        panel_s = 1.0 / cfg.panel_hz
        next_frame = next_panel = time.monotonic()
        gaze_s = 1.0 / cfg.gaze_scene_hz if cfg.gaze_scene_hz > 0 else float("inf")
        last = None
        # the newest snapshot not yet drawn as a full frame / shown in the panels: when
        # the runtime stops producing (a paused replay, a frozen core) the last one
        # must still be shown once its turn comes, not dropped by the rate limit
        unframed = unpanelled = None
        last_gaze = None
        last_scene = 0.0
        post = self.dispatch.post
        while not self._stop.wait(poll_s):
            try:
                snap = self.runtime.snapshot()
                now = time.monotonic()
                if snap is not last:
                    last = unframed = unpanelled = snap
                    self._poke_stream()
                    if self._scene_key(snap) != self._mirror_key:
                        self._ensure_mirror(snap)
                    gaze = (snap.gaze_px, snap.gaze_valid)
                    if now < next_frame and gaze != last_gaze and now - last_scene >= gaze_s:
                        # every scene batch costs each browser a render (software WebGL:
                        # most of a core), so gaze-only batches are capped at gaze_scene_hz
                        post(lambda snap=snap: self._gaze_job(snap), key="gaze")
                        last_gaze, last_scene = gaze, now
                if unframed is not None and now >= next_frame:
                    next_frame = max(next_frame + frame_s, now)
                    post(lambda snap=unframed: self._frame_job(snap), key="frame")
                    self.history.add(unframed)
                    last_gaze, last_scene = (unframed.gaze_px, unframed.gaze_valid), now
                    unframed = None
                if unpanelled is not None and now >= next_panel:
                    next_panel = max(next_panel + panel_s, now)
                    post(lambda snap=unpanelled: self._refresh_panels(snap), key="panels")
                    unpanelled = None
            except Exception:  # keep mirroring; a bad frame is logged, not fatal
                log.exception("publish loop frame failed")
                self._stop.wait(0.1)

    def _show_camera(self, image_rgb: np.ndarray) -> None:
        """On viser's loop: the image in the scene's frustum and in every panel."""
        if self.mirror is not None:
            self.mirror.set_camera_image(image_rgb)
        for panel in self._live_panels()[1]:
            panel.set_camera_image(image_rgb)

    def _frame_job(self, snap: Snapshot) -> None:
        if self.mirror is not None:
            self.mirror.update(snap)
            self.frames_published += 1

    def _gaze_job(self, snap: Snapshot) -> None:
        if self.mirror is not None:
            self.mirror.update_gaze(snap)
            self.gaze_updates += 1

    def _poke_stream(self) -> None:
        state = getattr(getattr(self._app, "state", None), "api", None)
        bc = getattr(state, "broadcaster", None)
        if bc is not None:
            bc.poke()

    def _project(self, p_world_m):
        m = self.mirror
        cam = None if m is None else m.camera()
        return None if cam is None else cam.project(p_world_m)

    def camera_frame(self) -> tuple[float, np.ndarray] | None:
        """Latest camera image (t_s, HxWx3 RGB) without overlays."""
        with self._camera_lock:
            return self._camera_frame

    def _camera_loop(self) -> None:
        from app.server.mirror_camera import MirrorCameraRenderer
        from app.server.scene_mirror import draw_gaze_overlay

        renderer = MirrorCameraRenderer(self.config.camera_render_size_px)
        period = 1.0 / self.config.camera_hz
        while not self._stop.wait(period):
            try:
                frame = self.runtime.camera_frame()
                mirror = self.mirror
                if frame is None and mirror is not None and mirror.model.ncam > 0:
                    image = renderer.render(mirror.model, mirror.qpos_copy())
                    frame = (time.monotonic(), image)
                if frame is None:
                    continue
                with self._camera_lock:
                    self._camera_frame = frame
                snap = self.runtime.snapshot()
                img = frame[1]
                size = (snap.extra or {}).get("camera_size_px", (640, 480))
                scale = img.shape[1] / float(size[0])
                tgt = None if snap.target_world_m is None else self._project(snap.target_world_m)
                if mirror is not None:
                    shown = draw_gaze_overlay(img, snap.gaze_px, tgt, scale)
                    self.dispatch.post(lambda i=shown: self._show_camera(i), key="cam")
            except Exception:
                log.exception("camera loop failed; retrying")
                renderer.close()
                self._stop.wait(1.0)
        renderer.close()
