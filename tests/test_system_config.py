"""The one system config: embedded defaults, the shipped configs/ restating them, a
folder / a file / one section's file, ``section.key=value`` overrides, clear errors."""

from __future__ import annotations

import argparse
import shutil

import pytest

from app.config.base import CONFIG_DIR, ConfigError, read_yaml
from app.system.cli_args import add_config_arguments, system_config_from_args
from app.system.config import SECTIONS, SystemConfig, load_system_config


def test_shipped_configs_equal_the_embedded_defaults():
    assert load_system_config(CONFIG_DIR) == SystemConfig() == load_system_config()
    for name, model in SECTIONS.items():
        data = read_yaml(CONFIG_DIR / f"{name}.yaml")
        # every file restates every top-level key of its section (nothing left implicit)
        assert set(data) == set(model.model_fields), name


def test_the_layout_of_controller_yaml_is_kept():
    data = read_yaml(CONFIG_DIR / "controller.yaml")
    assert data["ranges"]["bottom_radius_m"] == [0.01, 0.07]
    assert data["parameter_sets"][2] == {
        "wall_angle_deg": 30.0,
        "height_m": 0.05,
        "bottom_radius_m": 0.05,
    }


def test_folder_file_and_section_file(tmp_path):
    d = tmp_path / "cfg"
    shutil.copytree(CONFIG_DIR, d)
    (d / "gaze.yaml").unlink()  # a missing file = that section's defaults
    text = (d / "runtime.yaml").read_text().replace("robot_rate_hz: 20.0", "robot_rate_hz: 30.0")
    (d / "runtime.yaml").write_text(text)
    cfg = load_system_config(d)
    assert cfg.runtime.robot_rate_hz == 30.0 and cfg.gaze == SystemConfig().gaze
    # one section's own file
    assert load_system_config(d / "runtime.yaml").runtime.robot_rate_hz == 30.0
    # one file with sections
    one = tmp_path / "system.yaml"
    one.write_text("runtime:\n  robot_rate_hz: 25\ndevices:\n  gaze: {type: fake}\n")
    cfg = load_system_config(one)
    assert cfg.runtime.robot_rate_hz == 25.0 and cfg.devices.types()["gaze"] == "fake"


def test_overrides_are_section_dotted_keys():
    cfg = load_system_config(
        None,
        [
            "runtime.robot_rate_hz=30",
            "controller.threshold=0.5",
            "controller.ranges.height_m=[0.0, 0.1]",
            "controller.parameter_sets.2.height_m=0.08",
            "devices.gaze.type=fake",
            "devices.gaze.rate_hz=120",
        ],
    )
    assert cfg.runtime.robot_rate_hz == 30.0 and cfg.controller.threshold == 0.5
    assert cfg.controller.ranges.height_m == (0.0, 0.1)
    assert cfg.controller.parameter_sets[2].height_m == 0.08
    assert cfg.controller.parameter_sets[2].wall_angle_deg == 30.0  # the rest kept
    assert cfg.devices.gaze.rate_hz == 120.0
    # choosing another type drops the old type's settings
    back = cfg.with_overrides(["devices.gaze.type=sim"])
    assert back.devices.types()["gaze"] == "sim"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("robot_rate_hz=30", "must start with a section"),
        ("runtime.robot_rate_hz=0", r"robot_rate_hz = 0.*>= 1"),
        ("runtime.no_such_key=1", "unknown key 'no_such_key'"),
        ("controller.ranges.height_m=[0.2, 0.1]", r"ranges.height_m = \[0.2, 0.1\]"),
        ("devices.robot.type=kuka", "unknown robot device type 'kuka'"),
        ("sim.eye.rate_hz=oops", "rate_hz = 'oops'"),
    ],
)
def test_bad_overrides_name_key_value_and_range(override, message):
    with pytest.raises(ConfigError, match=message):
        load_system_config(None, [override])


def test_bad_files_name_the_file(tmp_path):
    bad = tmp_path / "system.yaml"
    bad.write_text("runtime: {robot_rate_hz: 30}\nrobots: {}\n")
    with pytest.raises(ConfigError, match=r"system.yaml: unknown top-level section.*'robots'"):
        load_system_config(bad)
    broken = tmp_path / "controller.yaml"
    broken.write_text("threshold: [0.5\n")
    with pytest.raises(ConfigError, match="controller.yaml: line"):
        load_system_config(broken)
    with pytest.raises(ConfigError, match="no such file or folder"):
        load_system_config(tmp_path / "missing.yaml")


def test_cli_arguments():
    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    args = parser.parse_args(
        ["--config", str(CONFIG_DIR), "--set", "runtime.task=cutting", "--set", "sim.seed=4"]
    )
    cfg = system_config_from_args(args)
    assert cfg.runtime.task == "cutting" and cfg.sim.seed == 4
    assert system_config_from_args(parser.parse_args([])) == SystemConfig()
