"""A MuJoCo renderer used on one thread can be closed on another (a world reset on the
tick thread, a runtime closed from the main thread): no EGL_BAD_ACCESS, and nothing
raised later when it is garbage-collected."""

from __future__ import annotations

import gc
import os
import sys
import threading

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def unraisable():
    seen: list = []
    old = sys.unraisablehook
    sys.unraisablehook = lambda u: seen.append(u)
    yield seen
    sys.unraisablehook = old


def _on_a_thread(fn) -> None:
    errors: list[BaseException] = []

    def run() -> None:
        try:
            fn()
        except BaseException as exc:  # noqa: BLE001 - re-raised on this thread
            errors.append(exc)

    t = threading.Thread(target=run)
    t.start()
    t.join(timeout=120)
    assert not t.is_alive()
    if errors:
        raise errors[0]


def test_sim_camera_rendered_on_a_thread_closes_on_another(unraisable):
    from app.sim.frames import SimFrameRenderer

    frames = SimFrameRenderer("grasping", 1)
    images = []
    _on_a_thread(lambda: images.append(frames.render(np.zeros(frames.model.nq))))
    assert images[0].ndim == 3 and images[0].any()
    depth = []
    _on_a_thread(lambda: depth.append(frames.camera.read_depth()))
    assert depth[0].max() > 0.0
    frames.render(np.zeros(frames.model.nq), scene_seed=2)  # rebind: the old one closes here
    _on_a_thread(lambda: frames.render(np.zeros(frames.model.nq)))
    frames.camera.close()
    gc.collect()
    assert not unraisable, [str(u.exc_value) for u in unraisable]


def test_mirror_camera_rendered_on_a_thread_closes_on_another(unraisable):
    from app.server.mirror_camera import MirrorCameraRenderer
    from app.sim import scene

    model = scene.build_model("grasping", seed=1)
    renderer = MirrorCameraRenderer((64, 48))
    images = []
    _on_a_thread(lambda: images.append(renderer.render(model, np.zeros(model.nq))))
    assert images[0].shape == (48, 64, 3)
    renderer.close()
    gc.collect()
    assert not unraisable, [str(u.exc_value) for u in unraisable]
