"""The console's fallback camera image: camera 0 of the mirrored scene, rendered offscreen."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from app.server.mirror_camera import MirrorCameraRenderer  # noqa: E402

_XML = """
<mujoco>
  <worldbody>
    <light pos="0 0 2"/>
    <camera name="cam" pos="0 0 1" xyaxes="1 0 0 0 1 0"/>
    <body name="box"><joint type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" rgba="1 0 0 1"/></body>
  </worldbody>
</mujoco>
"""


def test_renders_camera_zero_at_the_given_joint_state_and_follows_a_new_model():
    model = mujoco.MjModel.from_xml_string(_XML)
    renderer = MirrorCameraRenderer((64, 48))
    try:
        centred = renderer.render(model, np.array([0.0]))
        assert centred.shape == (48, 64, 3) and centred.dtype == np.uint8
        # the red box under the camera fills the image centre; moved aside, it does not
        assert centred[24, 32, 0] > 2 * int(centred[24, 32, 2])
        moved = renderer.render(model, np.array([1.0]))
        assert not np.array_equal(centred, moved)
        other = mujoco.MjModel.from_xml_string(_XML.replace("1 0 0 1", "0 0 1 1"))
        blue = renderer.render(other, np.array([0.0]))
        assert blue[24, 32, 2] > 2 * int(blue[24, 32, 0])
    finally:
        renderer.close()
