"""The evolution strategy's parameter averaging (``average``): the validated and kept policy is the mean of the
last generations' parameters, the search itself is unchanged, and a resumed run gives the same bits."""

import numpy as np
import pytest

from etc_marl.learning.evolution import EvolutionConfig, evolve
from etc_marl.learning.family_recipe import FamilyTrainConfig
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family

BASE = {"generations": 2, "population": 1, "draws": 1, "pool": 2, "validation_draws": 1, "hidden": (4,)}


def small_family(T=0.3) -> Family:
    """di-formation-family with short horizons and small teams (cheap enough for tests)."""
    d = family("di-formation-family").to_dict()
    d.update(T=T, formation={"polygon": {"N": [4, 5], "side": 2.0}}, name="small-di")
    return Family.from_dict(d)


def _state(path):
    with np.load(path / "state.npz") as z:
        return {k: z[k] for k in z.files}


def test_average_keeps_the_mean_of_the_last_generations_and_leaves_the_search_alone(tmp_path):
    fam = small_family(T=0.3)
    one = EvolutionConfig(**{**BASE, "generations": 1})
    evolve(fam, tmp_path / "plain", one, log=None)
    w1 = _state(tmp_path / "plain")["w"]
    evolve(fam, tmp_path / "plain", EvolutionConfig(**BASE), log=None)  # resumed: generation 2
    w2 = _state(tmp_path / "plain")["w"]
    cfg = EvolutionConfig(**{**BASE, "validate_every": 2, "average": 2})
    pol = evolve(fam, tmp_path / "avg", cfg, log=None)
    st = _state(tmp_path / "avg")
    np.testing.assert_array_equal(st["w"], w2)  # the same search: averaging only changes what is kept
    assert not np.array_equal(w1, w2)
    np.testing.assert_array_equal(st["best_w"], np.mean([w1, w2], axis=0))
    # the exported policy is that mean (two-logit head: logit 1 carries it)
    hidden = st["best_w"][: 4 * pol.layers[0][0].shape[1]].reshape(4, -1)
    np.testing.assert_array_equal(pol.layers[0][0], hidden)
    np.testing.assert_array_equal(st["recent"], [w1, w2])
    # resumed after one generation: the average still holds the generation before the resume
    evolve(fam, tmp_path / "avg2", EvolutionConfig(**{**cfg.__dict__, "generations": 1}), log=None)
    evolve(fam, tmp_path / "avg2", cfg, log=None)
    np.testing.assert_array_equal(_state(tmp_path / "avg2")["recent"], [w1, w2])


def test_average_errors_name_the_field():
    with pytest.raises(ValueError, match="average: got -1"):
        EvolutionConfig(average=-1)
    with pytest.raises(ValueError, match="average: got True"):
        FamilyTrainConfig(average=True)
    assert FamilyTrainConfig(average=5).evolution(None).average == 5
