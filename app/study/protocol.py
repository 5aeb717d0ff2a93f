"""The study's schedule from its config: pure functions, no I/O, deterministic.

Every planned trial gets a scene seed in [0, 2**31) drawn from the study seed and the
trial's identity (participant, condition, trial index), not from its position, so a
changed order or an added participant leaves every other trial's scene as it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.study.config import ASSISTANCE, TASKS, StudyConfig

SEED_LIMIT = 2**31  # scene seeds are 0 <= seed < 2**31


@dataclass(frozen=True, order=True)
class Condition:
    """One experimental condition. ``intent_adjusted`` is always False without
    assistance (there is no aid for the intent to adjust)."""

    task: str
    assistance: str
    intent_adjusted: bool

    @property
    def label(self) -> str:
        if self.assistance == "none":
            return "no assistance"
        aid = "guidance force" if self.assistance == "guidance" else "safety boundary"
        return f"{aid}, {'intent-adjusted' if self.intent_adjusted else 'not adjusted'}"


@dataclass(frozen=True)
class PlannedTrial:
    """One trial of the schedule. ``position`` is its place (0-based) in the
    participant's sequence; ``population_member`` is the simulated operator that stands
    in for the participant in a simulated run."""

    study: str
    participant: str
    participant_index: int
    position: int
    condition: Condition
    trial_index: int
    seed: int
    population_member: int

    @property
    def key(self) -> tuple[str, str, str, int, int]:
        c = self.condition
        return (self.participant, c.task, c.assistance, int(c.intent_adjusted), self.trial_index)


def conditions_for_task(cfg: StudyConfig, task: str) -> list[Condition]:
    """The task's conditions in canonical order: no assistance, then each aid with and
    without intent adjustment (as configured)."""
    out = []
    for a in cfg.assistance:
        if a == "none":
            out.append(Condition(task, "none", False))
        else:
            out.extend(Condition(task, a, bool(ia)) for ia in cfg.intent_adjustment)
    return out


def all_conditions(cfg: StudyConfig) -> list[Condition]:
    return [c for t in cfg.tasks for c in conditions_for_task(cfg, t)]


def williams_square(n: int) -> list[list[int]]:
    """Rows of a Williams balanced Latin square over ``n`` items: every item appears once
    in each row and each column, and (across all rows) every item is immediately
    followed by every other exactly once. For odd ``n`` that takes 2n rows (the square
    and its mirror image); for even ``n``, n rows."""
    if n < 1:
        raise ValueError(f"williams_square: n = {n} must be >= 1")
    first = [0]
    lo, hi = 1, n - 1
    take_lo = True
    while len(first) < n:
        if take_lo:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
        take_lo = not take_lo
    rows = [[(x + r) % n for x in first] for r in range(n)]
    if n % 2 == 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def derived_seed(*parts: int) -> int:
    """A seed in [0, 2**31) from integers (numpy SeedSequence), stable across runs."""
    state = np.random.SeedSequence([int(p) for p in parts]).generate_state(1, np.uint32)
    return int(state[0]) >> 1  # 0 <= seed < 2**31


def population_member(population_seed: int, participant_index: int) -> int:
    """The simulated operator population member of participant ``participant_index``."""
    return derived_seed(population_seed, participant_index, 0x0E0E)


def trial_seed(study_seed: int, participant_index: int, condition: Condition, trial_index: int):
    """The scene seed of one trial (target placement, noise), in [0, 2**31)."""
    return derived_seed(
        study_seed,
        participant_index,
        TASKS.index(condition.task),
        ASSISTANCE.index(condition.assistance),
        int(condition.intent_adjusted),
        trial_index,
        0x5EED,
    )


def condition_order(cfg: StudyConfig, participant_index: int, items: list[Condition]):
    """``items`` in participant ``participant_index``'s order (see OrderConfig)."""
    n = len(items)
    if cfg.order.counterbalance == "random":
        rng = np.random.default_rng([cfg.seed, participant_index, 0x0D])
        return [items[i] for i in rng.permutation(n)]
    rows = williams_square(n)
    # which row each participant gets: a seeded shuffle of the rows, cycled
    row_order = np.random.default_rng([cfg.seed, n, 0x1A]).permutation(len(rows))
    row = rows[int(row_order[participant_index % len(rows)])]
    return [items[i] for i in row]


def participant_sequence(cfg: StudyConfig, participant_index: int) -> list[Condition]:
    """One participant's conditions in the order they run them."""
    if not cfg.order.block_by_task:
        return condition_order(cfg, participant_index, all_conditions(cfg))
    k = participant_index % len(cfg.tasks)
    tasks = list(cfg.tasks[k:]) + list(cfg.tasks[:k])  # the first task alternates
    out: list[Condition] = []
    for t in tasks:
        out.extend(condition_order(cfg, participant_index, conditions_for_task(cfg, t)))
    return out


def schedule(cfg: StudyConfig) -> list[PlannedTrial]:
    """Every trial of the study, participant by participant, each in their order; a
    condition's trials run one after another."""
    out: list[PlannedTrial] = []
    for pi, pid in enumerate(cfg.participant_ids):
        member = population_member(cfg.simulated.population_seed, pi)
        position = 0
        for cond in participant_sequence(cfg, pi):
            for ti in range(cfg.trials_per_condition):
                out.append(
                    PlannedTrial(
                        study=cfg.name,
                        participant=pid,
                        participant_index=pi,
                        position=position,
                        condition=cond,
                        trial_index=ti,
                        seed=trial_seed(cfg.seed, pi, cond, ti),
                        population_member=member,
                    )
                )
                position += 1
    return out
