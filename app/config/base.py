"""Typed, validated configuration: YAML files in ``configs/`` -> frozen pydantic models.

Every component has one config model (a subclass of :class:`ConfigModel`). Its field
defaults are the embedded defaults (the paper's values), so nothing needs a file to run;
``configs/*.yaml`` restate them and can be copied and edited. Any value can be overridden
on the command line as ``--set dotted.key=value`` (the value is parsed as YAML).

A bad value fails at load with a :class:`ConfigError` naming the file, the dotted key,
the value given and what is allowed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

REPO_ROOT = Path(__file__).resolve().parents[2]
CONFIG_DIR = REPO_ROOT / "configs"

M = TypeVar("M", bound="ConfigModel")


class ConfigError(ValueError):
    """A configuration file or override is malformed or out of range."""


class ConfigModel(BaseModel):
    """Base of every component config: frozen, keyword-only, unknown keys rejected."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)


def describe_validation_error(err: dict[str, Any], source: str) -> str:
    """One pydantic error as 'source: key = value: message (allowed: ...)'."""
    key = ".".join(str(p) for p in err.get("loc", ())) or "<root>"
    value = err.get("input")
    ctx = err.get("ctx") or {}
    msg = err.get("msg", "invalid value")
    bounds = []
    for name, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        if name in ctx:
            bounds.append(f"{sym} {ctx[name]}")
    allowed = f" (allowed: {' and '.join(bounds)})" if bounds else ""
    if err.get("type") == "extra_forbidden":
        return f"{source}: unknown key '{key}' (value {value!r})"
    if err.get("type") == "missing":
        return f"{source}: missing required key '{key}'"
    return f"{source}: {key} = {value!r}: {msg}{allowed}"


def validate_config(model_cls: type[M], data: Any, *, source: str = "<config>") -> M:
    """Validate ``data`` (a mapping) into ``model_cls`` or raise :class:`ConfigError`."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: expected a mapping at the top level, got {type(data).__name__}"
        )
    try:
        return model_cls.model_validate(data)
    except ValidationError as exc:
        lines = [describe_validation_error(e, source) for e in exc.errors()]
        raise ConfigError("invalid configuration:\n  " + "\n  ".join(lines)) from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``dotted.key=value`` (value as YAML) into (path, value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected dotted.key=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"override {text!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc})") from None
    return path, value


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``dotted.key=value`` override applied."""
    import copy

    out = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for part in path[:-1]:
            part = _existing_key(node, part)
            child = node.get(part)
            if not isinstance(child, dict):
                child = {}
                node[part] = child
            node = child
        node[_existing_key(node, path[-1])] = value
    return out


def _existing_key(node: dict[str, Any], part: str) -> Any:
    """The key of ``node`` that ``part`` names: itself, or the int it spells when the
    mapping is keyed by ints (e.g. numbered parameter sets)."""
    if part not in node and part.lstrip("-").isdigit() and int(part) in node:
        return int(part)
    return part


def deep_merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``top`` merged in, mappings recursively (``top`` wins)."""
    out = dict(base)
    for key, value in top.items():
        key = _existing_key(out, key) if isinstance(key, str) else key
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping in a YAML file names the same key twice (the later would win silently)."""


class UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping with a key given twice."""

    def construct_mapping(self, node, deep=False):  # noqa: ANN001 - PyYAML's signature
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # '<<' merges: their keys may be overridden on purpose
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: PyYAML reports it below
                    continue
                if first is not None:
                    raise DuplicateKeyError(
                        None,
                        None,
                        f"duplicate key {key!r} (first on line {first.start_mark.line + 1})",
                        key_node.start_mark,
                    )
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


def load_yaml_text(text: str) -> Any:
    """``yaml.safe_load`` that refuses duplicate keys (:class:`DuplicateKeyError`)."""
    return yaml.load(text, Loader=UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; a syntax error or a key given twice names the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = load_yaml_text(text)
    except DuplicateKeyError as exc:
        line = exc.problem_mark.line + 1 if exc.problem_mark is not None else "?"
        raise ConfigError(f"{path}: line {line}: {exc.problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}:{where} YAML syntax error: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def load_config(
    model_cls: type[M],
    path: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    *,
    section: str | None = None,
) -> M:
    """Load ``model_cls`` from an optional YAML file (optionally one top-level section of
    it), apply command-line overrides, validate. With no file the embedded defaults apply."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        data = read_yaml(path)
        source = str(path)
        if section is not None:
            data = data.get(section, {}) or {}
            source = f"{path} [{section}]"
    if overrides:
        # Overrides apply on top of the full defaults, so a nested override such as
        # ``parameter_sets.2.height_m=0.1`` changes one field, not the whole entry.
        defaults = model_cls().model_dump(mode="python")
        data = apply_overrides(deep_merge(defaults, data), overrides)
        source += " + overrides"
    return validate_config(model_cls, data, source=source)
