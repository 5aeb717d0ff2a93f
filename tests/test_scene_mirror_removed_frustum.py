"""The camera image never lands on a removed camera frustum (the log race "Cannot
assign to 'image' on a removed CameraFrustumHandle"): a scene reset under the mirror
leaves the image to the panels, without an error on every frame."""

from __future__ import annotations

import os
import socket

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import viser  # noqa: E402

from app.server.scene_mirror import SceneMirror  # noqa: E402

XML = """
<mujoco>
  <worldbody>
    <camera name="scene" pos="0 -1 1" xyaxes="1 0 0 0 0.7 0.7"/>
    <geom type="box" size="0.1 0.1 0.1"/>
  </worldbody>
</mujoco>
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_camera_image_after_a_scene_reset_is_dropped_not_raised(caplog):
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        mirror = SceneMirror(server, mujoco.MjModel.from_xml_string(XML))
        img = np.zeros((48, 64, 3), dtype=np.uint8)
        mirror.set_camera_image(img)  # a live frustum takes it
        assert mirror.frustum is not None
        server.scene.reset()  # what a scene rebuild does first
        mirror.set_camera_image(img)
        mirror.set_camera_image(img)
        assert mirror.frustum is None
        assert sum("camera frustum gone" in r.message for r in caplog.records) == 1
    finally:
        server.stop()
