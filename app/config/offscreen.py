"""Offscreen MuJoCo rendering that any thread may close.

``mujoco.Renderer.render()`` leaves its EGL context current on the thread that rendered,
and EGL refuses to make a context current on a second thread while it is current on the
first (``EGL_BAD_ACCESS``), even after that thread ended. So a renderer closed, or
garbage-collected, on another thread than the one that last rendered (a world reset on
the core's tick thread, a runtime closed from the main thread, a console's camera thread
that ended) raises, and its ``__del__`` raises again as an unraisable warning.
:func:`render_and_release` renders, then unbinds the context from this thread, so the
renderer can be closed from any thread afterwards.
"""

from __future__ import annotations

import os

import numpy as np


def release_current_context() -> None:
    """Unbind this thread's current EGL context, if any (no-op for other GL backends)."""
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        return
    from mujoco import egl

    display = egl.EGL_DISPLAY
    if display is None or not egl.EGL.eglGetCurrentContext():
        return
    none = egl.EGL.EGL_NO_SURFACE
    egl.EGL.eglMakeCurrent(display, none, none, egl.EGL.EGL_NO_CONTEXT)


def render_and_release(renderer) -> np.ndarray:
    """``renderer.render()`` (a copy), leaving no GL context current on this thread."""
    try:
        return renderer.render().copy()
    finally:
        release_current_context()
