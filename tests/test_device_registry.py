"""Device registry: kinds, types, typed configs, lazy factories, clear errors."""

from __future__ import annotations

from typing import Literal

import pytest

from app.config.base import ConfigModel
from app.devices import registry
from app.devices.config import DevicesConfig
from app.devices.registry import DeviceContext, DeviceUnavailable, device_entry


def test_every_kind_has_a_sim_stand_in_and_a_fake():
    for kind in registry.KINDS:
        types = {e.type_name for e in registry.entries(kind)}
        assert {"sim", "fake"} <= types, kind
    assert [e.kind for e in registry.entries()] == sorted(
        (e.kind for e in registry.entries()), key=registry.KINDS.index
    )


def test_devices_config_validates_each_kind_into_its_type_model():
    cfg = DevicesConfig.model_validate({"gaze": {"type": "fake", "rate_hz": 120}})
    assert cfg.gaze.rate_hz == 120.0 and cfg.types() == {
        "gaze": "fake",
        "haptic": "sim",
        "depth": "sim",
        "robot": "sim",
    }
    assert cfg.any_sim and not cfg.all_sim and DevicesConfig().all_sim
    assert DevicesConfig.model_validate(cfg.model_dump()) == cfg  # round trip
    with pytest.raises(
        ValueError,
        match=r"unknown gaze device type 'nope' \(known: browser, fake, lsl, pupil, sim, tobii\)",
    ):
        DevicesConfig.model_validate({"gaze": {"type": "nope"}})
    with pytest.raises(ValueError, match="rate_hz = 0"):
        DevicesConfig.model_validate({"gaze": {"type": "fake", "rate_hz": 0}})
    with pytest.raises(ValueError, match="unknown key 'colour'"):
        DevicesConfig.model_validate({"depth": {"type": "sim", "colour": 1}})


class _TestGazeConfig(ConfigModel):
    type: Literal["test-missing-sdk"] = "test-missing-sdk"


def test_missing_sdk_names_the_extra_and_the_system_library():
    registry.register(
        device_entry(
            "gaze",
            "test-missing-sdk",
            config_model=_TestGazeConfig,
            factory="gazeguide_no_such_sdk_module:build",
            extra="lsl",
            system_libs=["liblsl"],
            summary="test entry",
        )
    )
    try:
        with pytest.raises(DeviceUnavailable, match=r"gazeguide\[lsl\].*liblsl"):
            registry.build("gaze", {"type": "test-missing-sdk"}, DeviceContext(clock=lambda: 0.0))
    finally:
        registry.unregister("gaze", "test-missing-sdk")  # gazeguide devices list must not show it


def test_device_entry_checks_its_arguments():
    with pytest.raises(ValueError, match="device kind 'arm'"):
        device_entry("arm", "x", config_model=_TestGazeConfig, factory="a:b")
    with pytest.raises(ValueError, match=r"type: Literal\['other'\]"):
        device_entry("gaze", "other", config_model=_TestGazeConfig, factory="a:b")
    with pytest.raises(ValueError, match="module.path:function"):
        device_entry("gaze", "test-missing-sdk", config_model=_TestGazeConfig, factory="a")


def test_fakes_build_through_the_registry():
    clock = lambda: 1.5  # noqa: E731
    ctx = DeviceContext(clock=clock)
    gaze = registry.build("gaze", {"type": "fake", "fixate_px": [10, 20]}, ctx)
    gaze.connect()
    samples = gaze.read_new()
    assert samples and (samples[0].x_px, samples[0].y_px) == (10.0, 20.0)
    robot = registry.build("robot", {"type": "fake", "start_tool_world_m": [0.1, 0, 0.2]}, ctx)
    assert robot.read_state().tool_pos_world_m == (0.1, 0.0, 0.2)
    assert ctx.built["gaze"] is gaze and ctx.built["robot"] is robot


def test_a_sim_device_without_the_world_says_how_to_build_it():
    with pytest.raises(DeviceUnavailable, match="needs the simulated world.*build_devices"):
        registry.build("haptic", {"type": "sim"}, DeviceContext(clock=lambda: 0.0))
