"""The scene mirror sends a body's pose only when it moved (viser would drop an unchanged
pose too, but only after an ``np.allclose`` per pose: most of its event loop's time in a
still scene, issue #12), and every body still ends where the simulation has it."""

from __future__ import annotations

import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import viser  # noqa: E402

from app.devices.fake_set import FakeClock, make_fake_devices  # noqa: E402
from app.runtime.core import Core  # noqa: E402
from app.runtime.fakes import FakeAssist, FakeGazePipeline  # noqa: E402
from app.server.scene_mirror import SceneMirror  # noqa: E402

# a hinged arm (moves) and a box on a slide (moves only when its joint does)
XML = """
<mujoco>
  <worldbody>
    <camera name="scene" pos="0 -1 1" xyaxes="1 0 0 0 0.7 0.7"/>
    <body name="arm" pos="0 0 0.1">
      <joint name="hinge" type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.01" fromto="0 0 0 0.2 0 0"/>
      <body name="hand" pos="0.2 0 0"><geom type="sphere" size="0.02"/></body>
    </body>
    <body name="box" pos="0.5 0 0.05">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.03 0.03 0.03"/>
    </body>
  </worldbody>
</mujoco>
"""


class RecordingHandle:
    """A viser scene handle that logs which poses are set, and sets them."""

    def __init__(self, handle, log: list, name: str) -> None:
        object.__setattr__(self, "_handle", handle)
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "_name", name)

    def __getattr__(self, attr):
        return getattr(self._handle, attr)

    def __setattr__(self, attr, value) -> None:
        self._log.append((self._name, attr))
        setattr(self._handle, attr, value)


class RecordingScene:
    def __init__(self, scene, log: list) -> None:
        self._scene, self.log, self.frames = scene, log, {}

    def add_frame(self, name, *args, **kwargs):
        frame = RecordingHandle(self._scene.add_frame(name, *args, **kwargs), self.log, name)
        self.frames[name] = frame
        return frame

    def __getattr__(self, attr):
        return getattr(self._scene, attr)


class RecordingServer:
    """The ViserServer surface the mirror uses, with its frames' pose sets logged."""

    def __init__(self, server) -> None:
        self.log: list = []
        self.scene = RecordingScene(server.scene, self.log)
        self._server = server

    def atomic(self):
        return self._server.atomic()


def _snapshot():
    clock = FakeClock()
    core = Core(make_fake_devices(clock), assist=FakeAssist(), gaze_pipeline=FakeGazePipeline())
    clock.t_s = 1e-3
    core.tick(clock.t_s)
    return core.snapshot()


def _poses_set(log: list) -> set[str]:
    return {name.split("/")[2] for name, attr in log if attr in ("position", "wxyz")}


def test_only_moved_bodies_are_sent_and_all_end_at_the_simulated_pose(free_port):
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        model = mujoco.MjModel.from_xml_string(XML)
        rec = RecordingServer(server)
        mirror = SceneMirror(rec, model)
        base = _snapshot()

        def frame_at(hinge: float, slide: float):
            return dataclasses.replace(base, qpos=np.array([hinge, slide]))

        mirror.update(frame_at(0.0, 0.0))
        assert _poses_set(rec.log) == {"b1_arm", "b2_hand", "b3_box"}  # the first: all
        rec.log.clear()
        mirror.update(frame_at(0.0, 0.0))
        assert _poses_set(rec.log) == set()  # nothing moved: no pose sent
        mirror.update(frame_at(0.7, 0.0))
        assert _poses_set(rec.log) == {"b1_arm", "b2_hand"}  # the box stayed
        rec.log.clear()
        mirror.update(frame_at(0.7, 0.1))
        assert _poses_set(rec.log) == {"b3_box"}

        data = mujoco.MjData(model)
        data.qpos[:] = [0.7, 0.1]
        mujoco.mj_kinematics(model, data)
        for name, frame in rec.scene.frames.items():
            bid = int(name.split("/")[2].split("_")[0][1:])
            if bid == 0:
                continue
            np.testing.assert_allclose(frame.position, data.xpos[bid], atol=1e-6)
            np.testing.assert_allclose(frame.wxyz, data.xquat[bid], atol=1e-6)
        cam = mirror.camera()
        assert cam is not None and cam.width_px == 640  # the camera of the last frame
    finally:
        server.stop()
