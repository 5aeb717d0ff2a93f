"""The generic config loader: YAML + overrides -> validated model, with clear errors."""

from __future__ import annotations

import pytest
from pydantic import Field

from app.config.base import ConfigError, ConfigModel, apply_overrides, load_config


class _Inner(ConfigModel):
    gain: float = Field(1.0, ge=0.0, le=2.0)


class _Demo(ConfigModel):
    name: str = "x"
    inner: _Inner = _Inner()


def test_defaults_without_file():
    cfg = load_config(_Demo)
    assert cfg.inner.gain == 1.0 and cfg.name == "x"


def test_file_and_override(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("name: y\ninner:\n  gain: 0.5\n")
    cfg = load_config(_Demo, path, ["inner.gain=1.5"])
    assert cfg.name == "y" and cfg.inner.gain == 1.5


def test_out_of_range_names_key_value_and_range(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("inner:\n  gain: 7\n")
    with pytest.raises(ConfigError) as exc:
        load_config(_Demo, path)
    text = str(exc.value)
    assert "inner.gain" in text and "7" in text and "<= 2" in text and str(path) in text


def test_unknown_key_is_refused(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("inner:\n  gian: 1\n")
    with pytest.raises(ConfigError, match="unknown key 'inner.gian'"):
        load_config(_Demo, path)


def test_yaml_syntax_error_names_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("name: y\ninner: [unclosed\n")
    with pytest.raises(ConfigError, match="line"):
        load_config(_Demo, path)


def test_override_without_equals_is_refused():
    with pytest.raises(ConfigError, match="dotted.key=value"):
        apply_overrides({}, ["inner.gain"])


def test_frozen():
    cfg = load_config(_Demo)
    with pytest.raises(Exception):  # noqa: B017 - pydantic raises ValidationError on frozen
        cfg.name = "z"


class _Numbered(ConfigModel):
    sets: dict[int, _Inner] = {1: _Inner(gain=0.5), 2: _Inner(gain=1.5)}


def test_nested_override_without_file_changes_one_field():
    cfg = load_config(_Numbered, None, ["sets.2.gain=0.25"])
    assert cfg.sets[2].gain == 0.25 and cfg.sets[1].gain == 0.5
