"""The study protocol: config validation, randomized and counterbalanced orders, seeds."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest

from app.config.base import ConfigError
from app.study.config import StudyConfig, load_study_config
from app.study.protocol import (
    all_conditions,
    participant_sequence,
    population_member,
    schedule,
    williams_square,
)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7, 10])
def test_williams_square_is_latin_and_carryover_balanced(n):
    rows = williams_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    for col in range(n):  # each item equally often in each position
        counts = Counter(row[col] for row in rows)
        assert set(counts) == set(range(n)) and len(set(counts.values())) == 1
    pairs = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    if n > 1:  # every ordered pair follows the same number of times
        expected = {(a, b) for a, b in itertools.permutations(range(n), 2)}
        assert set(pairs) == expected and len(set(pairs.values())) == 1


def test_shipped_config_loads_and_plans_the_paper_protocol():
    cfg = load_study_config("configs/study.yaml")
    conds = all_conditions(cfg)
    assert len(conds) == 10  # 2 tasks x (none + 2 aids x with/without intent)
    assert all(not c.intent_adjusted for c in conds if c.assistance == "none")
    plan = schedule(cfg)
    per_p = len(conds) * cfg.trials_per_condition
    assert len(plan) == len(cfg.participant_ids) * per_p
    for pid in cfg.participant_ids:
        mine = [t for t in plan if t.participant == pid]
        assert [t.position for t in mine] == list(range(per_p))
        assert Counter(t.condition for t in mine) == {c: cfg.trials_per_condition for c in conds}
        # a condition's trials run one after another
        for i in range(0, per_p, cfg.trials_per_condition):
            block = mine[i : i + cfg.trials_per_condition]
            assert len({t.condition for t in block}) == 1
            assert [t.trial_index for t in block] == list(range(cfg.trials_per_condition))
        assert len({t.population_member for t in mine}) == 1


def test_seeds_in_range_distinct_and_independent_of_order():
    cfg = StudyConfig(participants=8, seed=7)
    plan = schedule(cfg)
    seeds = [t.seed for t in plan]
    assert all(0 <= s < 2**31 for s in seeds)
    assert len(set(seeds)) == len(seeds)
    # changing the order scheme or adding participants leaves each trial's scene as it was
    other = schedule(
        cfg.model_copy(update={"order": cfg.order.model_copy(update={"counterbalance": "random"})})
    )
    more = schedule(cfg.model_copy(update={"participants": 9}))
    by_key = {t.key: t.seed for t in plan}
    assert all(by_key[t.key] == t.seed for t in other)
    assert all(by_key[t.key] == t.seed for t in more if t.key in by_key)
    # another study seed: other scenes
    assert {t.seed for t in schedule(cfg.model_copy(update={"seed": 8}))}.isdisjoint(seeds)
    assert schedule(cfg) == plan  # deterministic


def test_latin_square_counterbalances_first_condition_and_task_order():
    cfg = StudyConfig(participants=20, seed=3)
    first_task = Counter(participant_sequence(cfg, p)[0].task for p in range(20))
    assert first_task == {"cutting": 10, "grasping": 10}
    # within each task block of 5 conditions: over 10 participants (the 2n rows of the
    # odd Williams square) each condition comes first exactly twice
    for task in ("cutting", "grasping"):
        firsts = Counter()
        for p in range(10):
            seq = [c for c in participant_sequence(cfg, p) if c.task == task]
            firsts[seq[0]] += 1
        assert len(firsts) == 5 and set(firsts.values()) == {2}


def test_random_order_differs_between_participants_and_follows_the_seed():
    cfg = StudyConfig(participants=6, order={"counterbalance": "random", "block_by_task": False})
    seqs = [tuple(participant_sequence(cfg, p)) for p in range(6)]
    assert len(set(seqs)) > 1
    assert all(sorted(s) == sorted(all_conditions(cfg)) for s in seqs)
    again = [tuple(participant_sequence(cfg, p)) for p in range(6)]
    assert again == seqs
    other = StudyConfig(participants=6, seed=1, order=cfg.order)
    assert [tuple(participant_sequence(other, p)) for p in range(6)] != seqs


def test_each_simulated_participant_is_its_own_population_member():
    members = [population_member(0, i) for i in range(50)]
    assert len(set(members)) == 50 and all(0 <= m < 2**31 for m in members)
    assert population_member(1, 0) != members[0]


def test_participant_ids_and_bad_configs(tmp_path):
    assert StudyConfig(participants=3).participant_ids == ("P01", "P02", "P03")
    assert StudyConfig(participants=["A7", "B2"]).participant_ids == ("A7", "B2")
    bad = tmp_path / "s.yaml"
    bad.write_text("name: ok\ntrials_per_condition: 0\n")
    with pytest.raises(ConfigError, match="trials_per_condition"):
        load_study_config(bad)
    with pytest.raises(ConfigError, match="name"):
        load_study_config(None, ["name=../escape"])
    with pytest.raises(ConfigError, match="repeat"):
        load_study_config(None, ["participants=[A, A]"])
    with pytest.raises(ConfigError, match="assistance"):
        load_study_config(None, ["assistance=[none, wall]"])
    with pytest.raises(ConfigError, match="unknown key"):
        load_study_config(None, ["participant=3"])
