"""One source of truth for the live parameters: ranges, presets and task switching come
from the controller config the system runs with (API, console panel and core alike)."""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from types import SimpleNamespace

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from gui_stub import StubGui
from waiting import wait_for

from app.config.base import CONFIG_DIR  # noqa: E402
from app.runtime.api import ParamsOutOfRange, ParamsUpdate  # noqa: E402
from app.runtime.local import InProcessRuntime  # noqa: E402
from app.runtime.params import ParamSchema, default_schema  # noqa: E402
from app.server.console_gui import ClientPanel, History  # noqa: E402
from app.server.http_api import create_app  # noqa: E402
from app.system.build import build_core, build_devices  # noqa: E402
from app.system.config import load_system_config  # noqa: E402

TOKEN = "t"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
SET2 = {"bottom_radius_m": 0.05, "height_m": 0.05, "wall_angle_deg": 30.0}  # cutting
SET5 = {"bottom_radius_m": 0.03, "height_m": 0.05, "wall_angle_deg": 60.0}  # grasping
SET4 = {"bottom_radius_m": 0.05, "height_m": 0.10, "wall_angle_deg": 30.0}


def boundary(params) -> dict:
    d = params if isinstance(params, dict) else params.model_dump()
    return {k: d[k] for k in SET2}


# ---- the schema itself -------------------------------------------------------------


def test_ranges_and_presets_derive_from_the_controller_config():
    cfg = load_system_config(
        None, ["controller.ranges.height_m=[0.0, 0.1]", "controller.tasks.cutting.parameter_set=4"]
    ).controller
    s = ParamSchema.from_controller_config(cfg)
    assert (s.ranges["height_m"].lo, s.ranges["height_m"].hi) == (0.0, 0.1)
    assert s.ranges["max_adjust_height_m"].hi == pytest.approx(0.1)
    assert s.task_presets["cutting"].parameter_set == 4
    assert boundary(s.task_presets["cutting"].values()) == SET4
    assert [p.parameter_set for p in s.presets()] == [4, 5, 1, 2, 3, 4, 5, 6, 7, 8]
    assert boundary(s.initial("grasping")) == SET5
    with pytest.raises(ParamsOutOfRange) as exc:
        s.apply(s.initial("grasping"), ParamsUpdate(height_m=0.12))
    (problem,) = exc.value.problems
    assert problem["field"] == "height_m" and problem["allowed"] == ">= 0 and <= 0.1"
    assert (
        default_schema().apply(s.initial("grasping"), ParamsUpdate(height_m=0.12)).height_m == 0.12
    )


def test_task_switch_applies_the_preset_and_explicit_values_are_kept():
    s = default_schema()
    p = s.initial("grasping")
    p = s.apply(p, ParamsUpdate(task="cutting"))
    assert p.task == "cutting" and boundary(p) == SET2
    p = s.apply(p, ParamsUpdate(height_m=0.08))  # a supervisor's slider
    p = s.apply(p, ParamsUpdate(mode="guidance", threshold=0.5))  # other changes keep it
    p = s.apply(p, ParamsUpdate(task="cutting"))  # the same task: no switch
    assert p.height_m == 0.08
    p = s.apply(p, ParamsUpdate(task="grasping"))  # the next switch: its preset
    assert boundary(p) == SET5
    # the task and explicit values together: the explicit ones win
    p = s.apply(p, ParamsUpdate(task="cutting", wall_angle_deg=45.0))
    assert boundary(p) == {**SET2, "wall_angle_deg": 45.0}


# ---- the API path, on the real core built from a copied config ---------------------


def _runtime(cfg) -> InProcessRuntime:
    devices = build_devices(cfg)
    return InProcessRuntime(build_core(devices, cfg), realtime=False)


def _fakes() -> list[str]:
    return [f"devices.{k}.type=fake" for k in ("gaze", "haptic", "depth", "robot")]


@contextlib.contextmanager
def api(cfg):
    rt = _runtime(cfg)
    try:
        with TestClient(create_app(token=TOKEN, runtime=rt)) as c:
            c.rt = rt
            yield c
    finally:
        rt.close()


def test_a_narrowed_range_in_a_copied_config_is_what_the_api_refuses(tmp_path):
    d = tmp_path / "configs"
    shutil.copytree(CONFIG_DIR, d)
    ctl = d / "controller.yaml"
    ctl.write_text(ctl.read_text().replace("height_m: [0.0, 0.15]", "height_m: [0.0, 0.1]"))
    with api(load_system_config(d, _fakes())) as c:
        r = c.put("/api/params", json={"height_m": 0.12}, headers=AUTH)
        assert r.status_code == 422
        (err,) = r.json()["detail"]
        assert err["field"] == "height_m" and err["value"] == 0.12
        assert err["allowed"] == ">= 0 and <= 0.1"
        assert c.get("/api/params").json()["height_m"] == 0.05  # nothing applied
        schema = c.get("/api/params/schema").json()
        assert schema["ranges"]["height_m"]["max"] == 0.1
        assert schema["task_presets"]["cutting"]["parameter_set"] == 2
        # a malformed value is a 422 naming the same range
        r = c.put("/api/params", json={"height_m": "high"}, headers=AUTH)
        assert r.status_code == 422 and r.json()["detail"][0]["allowed"] == ">= 0 and <= 0.1"
    with api(load_system_config(None, _fakes())) as c:  # the shipped range takes 0.12
        assert c.put("/api/params", json={"height_m": 0.12}, headers=AUTH).status_code == 200


def test_api_task_switch_applies_the_preset_in_the_core(tmp_path):
    cfg = load_system_config(None, [*_fakes(), "controller.tasks.cutting.parameter_set=4"])
    with api(cfg) as c:
        flat = c.get("/api/params").json()
        assert flat["task"] == "grasping" and boundary(flat) == SET5  # flat leaves
        r = c.put("/api/params", json={"task": "cutting"}, headers=AUTH)
        assert r.status_code == 200 and boundary(r.json()["params"]) == SET4
        wait_for(lambda: c.rt.params().task == "cutting")
        assert boundary(c.get("/api/params").json()) == SET4
        assert c.rt.core.assist.settings.initial_boundary.height_m == 0.10
        c.put("/api/params", json={"height_m": 0.07}, headers=AUTH)
        c.put("/api/params", json={"mode": "guidance"}, headers=AUTH)
        wait_for(lambda: c.rt.params().mode == "guidance")
        assert c.get("/api/params").json()["height_m"] == 0.07  # kept
        c.put("/api/params", json={"task": "grasping"}, headers=AUTH)
        wait_for(lambda: c.rt.params().task == "grasping")
        assert boundary(c.get("/api/params").json()) == SET5


# ---- the panel path ----------------------------------------------------------------


def test_panel_ranges_presets_and_task_switch_follow_the_config():
    cfg = load_system_config(
        None, [*_fakes(), "controller.ranges.height_m=[0.0, 0.1]", "controller.threshold=0.5"]
    )
    rt = _runtime(cfg)
    try:
        client = SimpleNamespace(client_id=3, gui=StubGui())
        panel = ClientPanel(client, runtime=rt, token="sekret", history=History())
        gui, h = client.gui, client.gui.by_label
        assert gui.ranges["H height (cm)"] == (0.0, 10.0)  # the config's range, in cm
        assert h["threshold t"].value == 0.5  # the config's default
        assert "task: cutting (set 2)" in h["preset"].options
        h["token"].value = "sekret"
        h["Become supervisor"].user_sets(True, client)
        assert panel.supervisor
        h["task"].user_sets("cutting", client)
        wait_for(lambda: rt.params().task == "cutting")
        assert boundary(rt.params()) == SET2
        h["H height (cm)"].user_sets(8.0, client)  # an explicit value after the switch
        h["mode"].user_sets("guidance", client)
        wait_for(lambda: rt.params().mode == "guidance")
        assert rt.params().height_m == 0.08  # kept
        h["H height (cm)"].user_sets(12.0, client)  # beyond the config's range: refused
        time.sleep(0.05)
        assert rt.params().height_m == 0.08
        h["preset"].user_sets("set 7: theta 60 deg, H 10 cm, S 3 cm", client)
        wait_for(lambda: rt.params().wall_angle_deg == 60.0)
        assert boundary(rt.params()) == {
            "bottom_radius_m": 0.03,
            "height_m": 0.10,
            "wall_angle_deg": 60.0,
        }
        h["task"].user_sets("grasping", client)
        wait_for(lambda: rt.params().task == "grasping")
        assert boundary(rt.params()) == SET5
    finally:
        rt.close()
