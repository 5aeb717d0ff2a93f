"""The console's panel (app.server.console_gui.ClientPanel) with a stand-in GUI
(tests/gui_stub.py): roles and the commands they may send, the station's page for the
supervisor, slider mappings, presets, and a GUI flood's bounded cost. The runtime
behind it is the real one in simulation, with the commands it is sent recorded
(conftest.py)."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest
from gui_stub import StubGui

from app.runtime.api import EStop, SetOperator, SetParams, StartTrial
from app.server.console_gui import ClientPanel, History, slider_update, sliders


@pytest.fixture()
def panel(recorded_runtime):
    rt = recorded_runtime
    client = SimpleNamespace(client_id=7, gui=StubGui())
    p = ClientPanel(client, runtime=rt, token="sekret", history=History())
    yield p, client.gui.by_label, rt, client


def test_observer_controls_are_disabled_and_spoofed_changes_are_undone(panel):
    p, h, rt, client = panel
    s = h["S bottom radius (cm)"]
    assert s.disabled and h["E-STOP"].disabled and h["mode"].disabled
    s.user_sets(6.5, client)  # a crafted message despite the disabled control
    h["E-STOP"].user_sets(True, client)
    h["mode"].user_sets("none", client)
    assert rt.sent == []
    assert s.value == pytest.approx(3.0) and h["mode"].value == "boundary"


def test_only_a_supervisor_sees_the_station_page_and_its_token(recorded_runtime):
    client = SimpleNamespace(client_id=9, gui=StubGui())
    url = "http://127.0.0.1:8001/#token=sekret"
    p = ClientPanel(
        client, runtime=recorded_runtime, token="sekret", history=History(),
        station_page=lambda: url,
    )  # fmt: skip
    assert not p.station_frame.visible and "sekret" not in p.station_frame.content
    p.set_supervisor(True)
    assert p.station_frame.visible and f'src="{url}"' in p.station_frame.content
    p.set_supervisor(False)
    assert not p.station_frame.visible and p.station_frame.content == ""
    # without a station, nothing to show
    bare = ClientPanel(
        SimpleNamespace(client_id=10, gui=StubGui()), runtime=recorded_runtime,
        token="sekret", history=History(), station_page=lambda: None,
    )  # fmt: skip
    bare.set_supervisor(True)
    assert not bare.station_frame.visible


def test_wrong_token_stays_observer_right_token_enables_and_sends_si(panel):
    p, h, rt, client = panel
    h["token"].value = "nope"
    h["Become supervisor"].user_sets(True, client)
    assert not p.supervisor and h["S bottom radius (cm)"].disabled
    h["token"].value = "sekret"
    h["Become supervisor"].user_sets(True, client)
    assert p.supervisor and not h["S bottom radius (cm)"].disabled
    assert h["token"].value == ""  # not left on screen
    h["S bottom radius (cm)"].user_sets(5.5, client)
    h["d z (depth)"].user_sets(0.8, client)
    h["E-STOP"].user_sets(True, client)
    h["Start trial"].user_sets(True, client)
    cmds = rt.sent
    assert isinstance(cmds[0], SetParams) and cmds[0].update.bottom_radius_m == 0.055
    assert cmds[1].update.d == [0.3, 0.3, 0.8]
    assert isinstance(cmds[2], EStop) and isinstance(cmds[3], StartTrial)
    assert cmds[0].who == "viser:client7"


def test_panel_follows_changes_made_elsewhere(panel):
    p, h, rt, client = panel
    from app.runtime.api import ParamsUpdate

    rt.submit(SetParams(update=ParamsUpdate(height_m=0.12, mode="guidance")))
    t_end = time.monotonic() + 10
    while rt.params().height_m != 0.12 and time.monotonic() < t_end:
        time.sleep(0.01)
    p.refresh(rt.snapshot())
    assert h["H height (cm)"].value == pytest.approx(12.0) and h["mode"].value == "guidance"
    assert "SIMULATION" in next(v.content for k, v in h.items() if k.startswith("md"))


def test_operator_toggle_shows_who_operates_and_is_supervisor_only(panel):
    p, h, rt, client = panel
    take, back = (
        h["Person takes control (operator screen)"],
        h["Hand back to the simulated operator"],
    )
    p.refresh(rt.snapshot())
    assert take.visible and not back.visible and take.disabled
    take.user_sets(True, client)  # an observer's crafted click
    assert rt.sent == []
    h["token"].value = "sekret"
    h["Become supervisor"].user_sets(True, client)
    take.user_sets(True, client)
    assert rt.sent[-1] == SetOperator(kind="person", who="viser:client7")
    t_end = time.monotonic() + 10
    while rt.snapshot().extra.get("operator") != "person" and time.monotonic() < t_end:
        time.sleep(0.01)
    p.refresh(rt.snapshot())
    assert back.visible and not take.visible
    assert any("a person" in v.content for k, v in h.items() if k.startswith("md"))


def test_every_slider_maps_to_a_valid_update():
    from app.runtime.params import default_schema

    schema = default_schema()
    p = schema.initial("grasping")
    for spec in sliders(schema):
        for shown in (spec.lo, spec.hi):
            upd = slider_update(p, spec, shown)
            schema.apply(p, upd)  # within the schema's ranges at both ends


def test_slider_ranges_follow_the_controller_config():
    from app.config.controller import ControllerConfig
    from app.runtime.params import ParamSchema

    cfg = ControllerConfig.model_validate(
        {"ranges": {"height_m": [0.0, 0.1]}, "device": {"max_stiffness_n_per_m": 350.0}}
    )
    by_key = {s.key: s for s in sliders(ParamSchema.from_controller_config(cfg))}
    assert (by_key["height_m"].lo, by_key["height_m"].hi) == (0.0, 10.0)  # shown in cm
    assert by_key["boundary_stiffness_n_per_m"].hi == 350.0
    assert by_key["max_adjust_height_m"].hi == 10.0  # an adjustment within the range


def test_preset_menu_sends_the_paper_set(panel):
    p, h, rt, client = panel
    p.set_supervisor(True)
    h["preset"].user_sets("task: cutting (set 2)", client)
    h["preset"].user_sets("set 7: theta 60 deg, H 10 cm, S 3 cm", client)
    a, b = (c.update for c in rt.sent)
    assert (a.task, a.bottom_radius_m, a.height_m, a.wall_angle_deg) == ("cutting", 0.05, 0.05, 30)
    assert (b.task, b.bottom_radius_m, b.height_m, b.wall_angle_deg) == (None, 0.03, 0.1, 60)


def test_a_gui_flood_is_rate_limited_but_the_estop_is_not(recorded_runtime):
    """An observer's crafted flood (issue #12: 3-8 k messages/s) costs a bounded number
    of jobs; the supervisor's E-STOP after it is not dropped."""
    rt = recorded_runtime
    client = SimpleNamespace(client_id=8, gui=StubGui())
    posted = []  # what reaches the GUI thread
    p = ClientPanel(client, runtime=rt, token="sekret", history=History(), post=posted.append)
    h = client.gui.by_label
    slider = h["S bottom radius (cm)"]
    for i in range(2000):
        slider.user_sets(3.0 + (i % 2) * 0.5, client)
    assert 0 < len(posted) <= 200, len(posted)  # the burst, plus a little refill
    p.set_supervisor(True)
    for _ in range(2000):
        h["Start trial"].user_sets(True, client)
    h["E-STOP"].user_sets(True, client)
    assert isinstance(rt.sent[-1], EStop)
