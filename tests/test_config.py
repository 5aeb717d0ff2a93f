"""Controller config: the YAML restates the embedded (paper) defaults, and bad values
fail at load naming the key, the value and the allowed range."""

from __future__ import annotations

import pytest

from app.config.base import CONFIG_DIR, ConfigError, load_config, read_yaml
from app.config.controller import ControllerConfig
from app.controller.boundary import BoundaryParams

YAML = CONFIG_DIR / "controller.yaml"


def test_yaml_equals_embedded_defaults():
    assert load_config(ControllerConfig, YAML) == ControllerConfig()
    # and it restates every top-level section (nothing left to the defaults)
    assert set(read_yaml(YAML)) == set(ControllerConfig.model_fields)


def test_paper_parameter_sets_and_presets():
    cfg = ControllerConfig()
    table = {  # (theta deg, H cm, S cm), SPEC 6
        1: (30, 5, 3), 2: (30, 5, 5), 3: (30, 10, 3), 4: (30, 10, 5),
        5: (60, 5, 3), 6: (60, 5, 5), 7: (60, 10, 3), 8: (60, 10, 5),
    }  # fmt: skip
    for n, (th, h, s) in table.items():
        assert cfg.boundary_set(n) == BoundaryParams(
            bottom_radius_m=s / 100, height_m=h / 100, wall_angle_deg=th
        )
    assert cfg.task_boundary("cutting") == cfg.boundary_set(2)
    assert cfg.task_boundary("grasping") == cfg.boundary_set(5)
    assert cfg.tasks["grasping"].target_offset_m == pytest.approx(0.0335)
    assert cfg.tasks["cutting"].target_offset_m == 0.0
    assert cfg.threshold == 0.6 and cfg.sigma == (0.4, 0.4, 0.4) and cfg.d == (0.3, 0.3, 1.0)
    assert (cfg.max_adjust.bottom_radius_m, cfg.max_adjust.height_m) == (-0.02, 0.05)
    assert cfg.max_adjust.wall_angle_deg == 25.0
    assert cfg.ranges.bottom_radius_m == (0.01, 0.07) and cfg.ranges.height_m == (0.0, 0.15)
    assert cfg.ranges.wall_angle_deg == (5.0, 85.0)
    assert cfg.device.peak_force_n == 3.3 and cfg.device.max_stiffness_n_per_m == 400.0


def test_assist_settings_from_config_and_live_params():
    from app.runtime.api import TunableParams

    cfg = ControllerConfig()
    s = cfg.assist_settings("cutting")
    assert s.initial_boundary == cfg.boundary_set(2)
    assert s.force_cap_n == 3.3 and s.boundary_stiffness_n_per_m == 300.0
    p = TunableParams(task="cutting", sigma=0.3, boundary_stiffness_n_per_m=250.0)
    s2 = cfg.assist_settings(p.task, **p.model_dump(exclude={"task", "mode", "intent_adjusted"}))
    assert s2.sigma == (0.3, 0.3, 0.3) and s2.boundary_stiffness_n_per_m == 250.0
    with pytest.raises(ValueError, match="boundary_damping_n_s_per_m = 9.0.*<= 4.0"):
        cfg.assist_settings("cutting", boundary_damping_n_s_per_m=9.0)
    with pytest.raises(TypeError, match="unknown overrides"):
        cfg.assist_settings("cutting", stiffness=1.0)
    with pytest.raises(KeyError, match="painting"):
        cfg.assist_settings("painting")


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("threshold=1.5", ["threshold = 1.5", "allowed: < 1.0"]),
        ("parameter_sets.2.height_m=0.2", ["parameter_sets.2.height_m = 0.2", "<= 0.15"]),
        ("parameter_sets.5.wall_angle_deg=2", ["parameter_sets.5.wall_angle_deg = 2", ">= 5.0"]),
        ("parameter_sets.1.bottom_radius_m=0.08", ["bottom_radius_m = 0.08", "<= 0.07"]),
        (
            "rendering.boundary_stiffness_n_per_m=500",
            ["boundary_stiffness_n_per_m = 500", "Geomagic Touch", "<= 400.0"],
        ),
        ("rendering.boundary_damping_n_s_per_m=5", ["boundary_damping_n_s_per_m = 5", "<= 4.0"]),
        ("rendering.force_cap_n=4", ["force_cap_n = 4", "<= 3.3"]),
        ("rendering.guidance_force_cap_n=1.5", ["guidance_force_cap_n = 1.5", "<= 0.9"]),
        ("max_adjust.height_m=0.3", ["max_adjust.height_m = 0.3", "<= 0.15"]),
        ("rate_limits.height_m_per_s=0", ["rate_limits.height_m_per_s = 0", "> 0.0"]),
        ("sigma=[0.4, 0.4, 3.0]", ["sigma", "[0.05, 1.0]"]),
        ("d=[0.3, 0.3, 1.2]", ["d", "[0, 1]"]),
        ("ranges.height_m=[0.1, 0.05]", ["ranges.height_m = [0.1, 0.05]", "min <= max"]),
        ("tasks.cutting.parameter_set=9", ["tasks.cutting.parameter_set = 9", "<= 8"]),
        ("workspace.scale=[4, -1, 4]", ["workspace", "scale"]),
        ("workspace.R_world_device=[[1,0,0],[0,1,0],[0,0,-1]]", ["workspace", "rotation"]),
        ("intent.window_s=-2", ["intent.window_s = -2", "> 0.0"]),
        (
            "tasks.grasping.target_offset_direction=sideways",
            ["tasks.grasping.target_offset_direction", "sideways", "view_ray"],
        ),
        ("stiffness=3", ["unknown key 'stiffness'"]),
    ],
)
def test_bad_values_fail_with_key_value_and_range(override, expected):
    with pytest.raises(ConfigError) as info:
        load_config(ControllerConfig, YAML, [override])
    msg = str(info.value)
    assert str(YAML) in msg
    for part in expected:
        assert part in msg, (part, msg)


def test_parameter_sets_must_be_complete(tmp_path):
    text = YAML.read_text().replace(
        "  8: {wall_angle_deg: 60.0, height_m: 0.10, bottom_radius_m: 0.05}\n", ""
    )
    bad = tmp_path / "controller.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match="exactly 1..8"):
        load_config(ControllerConfig, bad)


def test_guidance_cap_limit_is_the_continuous_rating_at_load_in_overrides_and_in_the_api():
    from app.runtime.api import ParamsUpdate, TunableParams

    cfg = ControllerConfig()
    limit = cfg.device.continuous_force_n
    with pytest.raises(ConfigError, match="guidance_force_cap_n"):
        load_config(ControllerConfig, None, [f"rendering.guidance_force_cap_n={limit + 0.1}"])
    with pytest.raises(ValueError, match="guidance_force_cap_n"):
        cfg.assist_settings("grasping", guidance_force_cap_n=limit + 0.1)
    assert cfg.assist_settings("grasping", guidance_force_cap_n=limit).guidance_force_cap_n == limit
    from app.runtime.params import ParamSchema, ParamsOutOfRange

    schema = ParamSchema.from_controller_config(cfg)  # what the API refuses with a 422
    base = schema.initial("grasping")
    with pytest.raises(ParamsOutOfRange):
        schema.apply(base, ParamsUpdate(guidance_force_cap_n=limit + 0.1))
    assert (
        schema.apply(base, ParamsUpdate(guidance_force_cap_n=limit)).guidance_force_cap_n == limit
    )
    assert isinstance(base, TunableParams)
