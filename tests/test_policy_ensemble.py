"""An ensemble of policies as one wider MLP (etc_marl.learning.ensemble, D71): the mean of its members' logits."""

import json

import numpy as np
import pytest
from test_teacher import small_family  # tests/ is on the path (pytest prepend mode)

from etc_marl.analysis.family_compare import run_draws
from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.core.observation import OBS_DIM, OBS_DIM_HISTORY, local_observations
from etc_marl.core.simulator import BatchSimulator
from etc_marl.learning.dagger import export_student
from etc_marl.learning.ensemble import ensemble_layers, export_ensemble, main

META = {"obs_normalization": "symlog", "lam": 0.0, "knob": None, "eta_max": 0.0, "scenario": "small-di"}


def _member(tmp_path, name, seed, hidden=(6, 5), dim=OBS_DIM, **meta):
    """A random tanh MLP dim → hidden → 2, written as a policy file; biases nonzero so that their mean matters."""
    rng = np.random.default_rng(seed)
    sizes = [dim, *hidden, 2]
    layers = [(rng.normal(0, 1, (b, a)), rng.normal(0, 0.5, b)) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    return export_student(layers, tmp_path / f"{name}.npz", {**META, "seed": seed, "agent_steps": 10 * seed, **meta})


def test_the_ensemble_is_the_mean_of_its_members_outputs(tmp_path):
    # members of different widths: the blocks need not be equal
    files = [_member(tmp_path, f"m{k}", k, hidden=(4 + k, 3 + 2 * k)) for k in range(3)]
    ens = export_ensemble(files, tmp_path / "ens.npz")
    members = [LearnedPolicy(f) for f in files]
    assert [W.shape for W, _ in ens.layers] == [(4 + 5 + 6, OBS_DIM), (3 + 5 + 7, 15), (2, 15)]
    # observations of the right scale: symlog views of a simulated team, and random ones
    sim = BatchSimulator(small_family(T=0.3).draws([1, 2]), parallel=False)
    sim.reset([1, 2])
    sim.step(np.ones((sim.B, sim.N), dtype=bool))
    x_sim = local_observations(sim, "symlog")
    x_rand = np.random.default_rng(9).normal(0, 2, (7, 5, OBS_DIM))
    for x in (x_sim, x_rand):
        want = np.mean([m.head(x) for m in members], axis=0)
        np.testing.assert_allclose(ens.head(x), want, rtol=0, atol=1e-12)
        # the decision: the mean of the members' logit differences is positive
        np.testing.assert_array_equal(ens(x), want[..., 1] > want[..., 0])
    # one member is itself
    one = ensemble_layers([members[0].layers])
    for (W, b), (W0, b0) in zip(one, members[0].layers, strict=True):
        np.testing.assert_array_equal(W, W0)
        np.testing.assert_array_equal(b, b0)
    meta = json.loads((tmp_path / "ens.json").read_text())
    assert [m["seed"] for m in meta["ensemble"]] == [0, 1, 2] and meta["agent_steps"] == 30
    assert meta["obs_layout"] == members[0].meta["obs_layout"] and meta["scenario"] == "small-di"


def test_an_ensemble_loads_and_runs_on_draws_of_another_N(tmp_path):
    files = [_member(tmp_path, f"m{k}", k) for k in range(2)]
    main([str(tmp_path / "ens.npz"), *map(str, files)])
    ens = LearnedPolicy(tmp_path / "ens.npz")
    big = small_family(T=0.3, N=(9, 9)).draw(0)  # the members' family is N in {4, 5}
    rec = run_draws(ens, [big], [5])[0]
    assert rec.messages >= big.N and np.isfinite(rec.P_T)
    # with deterministic members, the ensemble's episode is reproducible
    assert run_draws(LearnedPolicy(tmp_path / "ens.npz"), [big], [5])[0].messages == rec.messages


def test_a_mismatched_member_is_refused(tmp_path):
    a = _member(tmp_path, "a", 0)
    wide = _member(tmp_path, "wide", 1, dim=OBS_DIM_HISTORY)  # layout 3 (D64): another observation
    with pytest.raises(ValueError, match="field 'obs_layout' is .* expected .* must read and act alike"):
        export_ensemble([a, wide], tmp_path / "ens.npz")
    other = _member(tmp_path, "other", 2, scenario="ss-formation-family")
    with pytest.raises(ValueError, match="field 'scenario' is 'ss-formation-family', expected 'small-di'"):
        export_ensemble([a, other], tmp_path / "ens.npz")
    deep = _member(tmp_path, "deep", 3, hidden=(4, 4, 4))
    with pytest.raises(ValueError, match=r"members\[1\]: 4 layers, expected 3"):
        export_ensemble([a, deep], tmp_path / "ens.npz")
    with pytest.raises(ValueError, match="members: got none"):
        ensemble_layers([])
    assert not (tmp_path / "ens.npz").exists()


def test_evolution_from_an_ensemble_with_keep_zeros_keeps_its_members_apart(tmp_path):
    from etc_marl.learning.evolution import EvolutionConfig, evolve

    files = [_member(tmp_path, f"m{k}", k, hidden=(3, 3)) for k in range(2)]
    start = export_ensemble(files, tmp_path / "ens.npz")
    cfg = EvolutionConfig(
        generations=2, population=2, draws=2, pool=2, validate_every=1, validation_draws=1, sigma=0.5, lr=0.5
    )
    runs = {}
    for keep in (True, False):
        cfg_k = EvolutionConfig(**{**cfg.__dict__, "init": str(start.path), "keep_zeros": keep})
        runs[keep] = evolve(small_family(T=0.3), tmp_path / f"es_{keep}", cfg_k, log=None)
    W1, W1_0 = runs[True].layers[1][0], start.layers[1][0]
    off = np.ones_like(W1, dtype=bool)
    off[:3, :3] = off[3:, 3:] = False  # member k's block
    assert np.all(W1[off] == 0.0) and np.all(W1_0[off] == 0.0)
    # the search moved the blocks, and without keep_zeros it moves the zeros too
    assert not np.array_equal(W1[~off], W1_0[~off]) or not np.array_equal(runs[True].layers[0][0], start.layers[0][0])
    assert np.any(runs[False].layers[1][0][off] != 0.0)
