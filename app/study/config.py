"""The study protocol's typed config (``configs/study.yaml``; copy it and edit the copy).

A study is participants x conditions x trials. Conditions are {cutting, grasping} x
{no assistance, guidance force, safety boundary}, the assisted ones with and without
intent adjustment (SPEC 8): ten conditions with the defaults. Each participant runs
every condition ``trials_per_condition`` times, in an order randomized for that
participant from ``seed`` and counterbalanced across participants (``order``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from app.config.base import ConfigModel, load_config
from app.runtime.study_index import check_study_name

TASKS = ("cutting", "grasping")
ASSISTANCE = ("none", "guidance", "boundary")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class OrderConfig(ConfigModel):
    """How each participant's condition order is made.

    ``counterbalance``: ``latin_square`` gives participant k row k of a Williams balanced
    Latin square over the conditions (each condition first equally often and each
    condition following every other equally often, across a multiple of the square's
    rows), the rows taken in an order shuffled from the study seed; ``random`` gives
    each participant an independent random permutation from the seed.
    ``block_by_task``: run all of one task's conditions, then the other task's; the task
    that comes first alternates from participant to participant.
    """

    counterbalance: Literal["latin_square", "random"] = "latin_square"
    block_by_task: bool = True


class SimulatedConfig(ConfigModel):
    """Simulated participants (``study run --simulated``): participant i is the
    population member ``population_member(population_seed, i)`` of the simulated
    operator population (``sim.operator``), the same member for all their trials."""

    population_seed: int = Field(0, ge=0, lt=2**31)
    max_sim_s: float | None = Field(None, gt=0.0)


class SystemRef(ConfigModel):
    """The system config the trials run with (app.system.config): a folder like
    ``configs/`` or one YAML file with sections (None: the embedded defaults) and
    ``section.key=value`` overrides (``controller.threshold=0.5``)."""

    config: str | None = None
    set: tuple[str, ...] = ()


class StudyConfig(ConfigModel):
    """One study's protocol. ``name`` is its folder under the runs directory."""

    name: str = "study"
    seed: int = Field(0, ge=0, lt=2**31)
    participants: int | tuple[str, ...] = 12
    tasks: tuple[Literal["cutting", "grasping"], ...] = TASKS
    assistance: tuple[Literal["none", "guidance", "boundary"], ...] = ASSISTANCE
    intent_adjustment: tuple[bool, ...] = (True, False)
    trials_per_condition: int = Field(3, ge=1, le=20)
    order: OrderConfig = Field(default_factory=OrderConfig)
    simulated: SimulatedConfig = Field(default_factory=SimulatedConfig)
    system: SystemRef = Field(default_factory=SystemRef)
    record_traces: bool = True

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        return check_study_name(v)

    @field_validator("participants")
    @classmethod
    def _participants(cls, v: int | tuple[str, ...]) -> int | tuple[str, ...]:
        if isinstance(v, int):
            if not 1 <= v <= 1000:
                raise ValueError(f"participants = {v}: a count in [1, 1000] or a list of ids")
            return v
        if not v:
            raise ValueError("participants: the list of ids is empty")
        if len(set(v)) != len(v):
            raise ValueError(f"participants: ids repeat in {list(v)}")
        for p in v:
            if not _NAME.match(p):
                raise ValueError(f"participant id {p!r}: letters, digits, '_', '-', '.' only")
        return v

    @model_validator(mode="after")
    def _nonempty(self) -> StudyConfig:
        for key in ("tasks", "assistance", "intent_adjustment"):
            values = getattr(self, key)
            if not values:
                raise ValueError(f"{key}: at least one value")
            if len(set(values)) != len(values):
                raise ValueError(f"{key}: values repeat in {list(values)}")
        return self

    @property
    def participant_ids(self) -> tuple[str, ...]:
        if isinstance(self.participants, int):
            width = max(2, len(str(self.participants)))
            return tuple(f"P{i + 1:0{width}d}" for i in range(self.participants))
        return self.participants


def load_study_config(
    path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()
) -> StudyConfig:
    """The study config from ``path`` (None: the embedded defaults) with ``key=value``
    overrides; errors raise :class:`app.config.ConfigError` naming file, key and value."""
    return load_config(StudyConfig, path, tuple(overrides))
