"""The family recipe's distillation balance (D66): the broadcast class's weight and the teacher's share of the
executed decisions in DAgger's later iterations."""

import json

import numpy as np
import pytest

from etc_marl.baselines.teacher import LookaheadTeacher
from tests.test_teacher import small_family


def test_recipe_hands_its_balance_to_the_distillation_and_keeps_the_old_defaults():
    from etc_marl.learning.family_recipe import FamilyTrainConfig

    old = FamilyTrainConfig().dagger()
    assert (old.pos_weight, old.beta) == (1.0, 0.0)  # the recipe as shipped before D66
    new = FamilyTrainConfig(dagger_pos_weight=3.0, dagger_beta=0.5).dagger()
    assert (new.pos_weight, new.beta) == (3.0, 0.5)
    with pytest.raises(ValueError, match="dagger_pos_weight: got 0"):
        FamilyTrainConfig(dagger_pos_weight=0)
    with pytest.raises(ValueError, match="dagger_beta: got 1.5"):
        FamilyTrainConfig(dagger_beta=1.5)


def _rows(folder):
    return [json.loads(line) for line in (folder / "progress.jsonl").read_text().splitlines()]


def test_a_heavier_broadcast_class_makes_the_student_broadcast_more(tmp_path):
    pytest.importorskip("torch")
    from etc_marl.learning.dagger import DaggerConfig, distil

    fam = small_family(T=1.0)
    rates = {}
    for w in (1.0, 30.0):
        cfg = DaggerConfig(iterations=1, draws=2, horizon=10, epochs=20, batch_size=64, hidden=(8,), pos_weight=w)
        distil(fam, tmp_path / str(w), cfg, log=None)
        (row,) = _rows(tmp_path / str(w))
        rates[w] = row
    # iteration 0 is the teacher's own data: the same labels for both fits
    assert rates[1.0]["teacher_rate"] == rates[30.0]["teacher_rate"] > 0
    assert rates[30.0]["student_rate"] > rates[1.0]["student_rate"]
    assert rates[30.0]["recall"] > rates[1.0]["recall"]


def test_beta_one_visits_the_teachers_own_states_and_beta_zero_the_students(tmp_path):
    pytest.importorskip("torch")
    from etc_marl.learning.dagger import TRAIN_SEED, DaggerConfig, collect, distil

    fam = small_family(T=1.0)
    kw = dict(iterations=2, draws=2, horizon=10, epochs=5, hidden=(8,))
    for beta in (1.0, 0.0):
        distil(fam, tmp_path / str(beta), DaggerConfig(beta=beta, **kw), log=None)
    seeds = [TRAIN_SEED + 2, TRAIN_SEED + 3]  # iteration 1's draws (seed 0, 2 draws an iteration)
    teacher = LookaheadTeacher(0.01, 10, "never")
    obs, lab, _ = collect(fam.draws(seeds), seeds, teacher, None)
    with np.load(tmp_path / "1.0" / "data_1.npz") as z:
        np.testing.assert_array_equal(z["obs"], obs)  # every decision executed was the teacher's
        np.testing.assert_array_equal(z["labels"], lab)
    with np.load(tmp_path / "0.0" / "data_1.npz") as z:
        assert z["obs"].shape != obs.shape or not np.array_equal(z["obs"], obs)
