"""Layout 3 (D64): layout 1 + agent i's history (heard_min, heard_mean, degree), chosen by the policy."""

import json

import numpy as np
import pytest
from test_teacher import small_family  # tests/ is on the path (pytest prepend mode)

from etc_marl import preset
from etc_marl.analysis.family_compare import run_draws
from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.core.observation import (
    HISTORY_FIELDS,
    OBS_DIM,
    OBS_DIM_HISTORY,
    Observer,
    layout,
    local_observations,
    obs_dim,
)
from etc_marl.core.simulator import BatchSimulator

_H = {name: OBS_DIM + k for k, (name, _) in enumerate(HISTORY_FIELDS)}


def test_layout_3_appends_the_history_fields_and_leaves_layouts_1_and_2_alone():
    three = layout(history=True)
    assert three["version"] == 3 and three["dim"] == OBS_DIM_HISTORY == OBS_DIM + 3 == obs_dim(history=True)
    assert {k: v for k, v in three["fields"].items() if k not in _H} == layout()["fields"]
    assert layout()["version"] == 1 and layout(ack=True)["version"] == 2
    with pytest.raises(ValueError, match="history: got True over a channel with acknowledgements"):
        layout(ack=True, history=True)


def test_history_fields_of_a_hand_built_case():
    """Agents broadcast at chosen slots; the fields are what each agent counts of its neighbours' messages."""
    sc = preset("di-formation")
    sim = BatchSimulator(sc, 1)
    sim.reset(seed=0)
    g = sim.graphs
    ptr, idx = g.nbr_ptr[0], g.nbr_idx[0]
    nbrs = [list(idx[ptr[i] : ptr[i + 1]]) for i in range(sc.N)]
    plain = local_observations(sim, "none")
    # slot 1: agent 0 broadcasts; slots 2, 3: nobody; then read the view
    for k in range(3):
        bc = np.zeros((1, sc.N), dtype=bool)
        bc[0, 0] = k == 0
        sim.step(bc)
    obs = local_observations(sim, "none", history=True)
    since = obs[0, :, OBS_DIM - 1]  # each agent's own "since": its neighbours' are what it heard
    assert since[0] == 2.0  # agent 0 sent two slots ago
    for i in range(sc.N):
        heard = [since[j] for j in nbrs[i]]
        assert obs[0, i, _H["degree"]] == len(nbrs[i])
        assert obs[0, i, _H["heard_min"]] == min(heard)
        np.testing.assert_allclose(obs[0, i, _H["heard_mean"]], np.mean(heard), rtol=1e-6)
        if 0 in nbrs[i]:
            assert obs[0, i, _H["heard_min"]] == 2.0
    # the layout-1 prefix is layout 1's view, bit for bit; symlog maps each history entry by log1p
    np.testing.assert_array_equal(obs[..., :OBS_DIM], local_observations(sim, "none"))
    sym = local_observations(sim, "symlog", history=True)
    np.testing.assert_allclose(sym[..., OBS_DIM:], np.log1p(obs[..., OBS_DIM:]), rtol=1e-6)
    assert plain.shape[-1] == OBS_DIM


def test_the_observer_gives_the_history_fields_slot_after_slot():
    sc = preset("ss-formation")
    sim = BatchSimulator([sc, sc], parallel=False)
    sim.reset([1, 2])
    observe = Observer(sim, "symlog", history=True)
    rng = np.random.default_rng(0)
    for _ in range(6):
        np.testing.assert_array_equal(observe(), local_observations(sim, "symlog", history=True))
        sim.step(rng.random((2, sc.N)) < 0.3)


def test_history_is_refused_where_what_an_agent_heard_is_not_its_neighbours_last_broadcast():
    sc = preset("di-formation")
    sim = BatchSimulator(sc.replace(channel={"kind": "bernoulli", "p_loss": 0.3}), 1)
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="history: scenario .* expected a perfect channel without delay"):
        local_observations(sim, history=True)


def _layout_3_policy(tmp_path):
    """A shipped layout-1 family policy widened to layout 3 with weights on the history fields."""
    from pathlib import Path

    from etc_marl.baselines import shipped

    src = Path(shipped.__file__).parent / "di-formation-family-local.npz"
    meta = json.loads(src.with_suffix(".json").read_text())
    with np.load(src) as z:
        arrays = dict(z)
    W0 = arrays["W0"]
    extra = np.random.default_rng(3).normal(0.0, 1.0, (W0.shape[0], OBS_DIM_HISTORY - OBS_DIM))
    arrays["W0"] = np.concatenate([W0, extra], axis=1)
    meta["obs_layout"] = layout(history=True)
    dst = tmp_path / "hist.npz"
    np.savez(dst, **arrays)
    dst.with_suffix(".json").write_text(json.dumps(meta))
    return dst, src


def test_a_layout_3_policy_runs_on_another_N_and_a_layout_1_policy_is_unchanged(tmp_path):
    path, src = _layout_3_policy(tmp_path)
    pol = LearnedPolicy(path)
    assert pol.history and pol.obs_dim == OBS_DIM_HISTORY
    old = LearnedPolicy(src)
    assert not old.history
    big = small_family(T=0.3, N=(9, 9)).draw(0)  # the shipped policy was trained on N = 5 … 10 (not 9 alone)
    rec = run_draws(pol, [big], [5])[0]
    assert rec.messages >= big.N and np.isfinite(rec.P_T)
    # a layout-1 policy reads the layout-1 prefix of a layout-3 view: the same decisions as before
    sim = BatchSimulator(big, 1)
    sim.reset(seed=5)
    sim.step(np.ones((1, big.N), dtype=bool))
    np.testing.assert_array_equal(old(local_observations(sim, history=True)), old(local_observations(sim)))
    # and the history fields change a layout-3 policy's output
    assert not np.array_equal(pol.head(local_observations(sim, history=True)), old.head(local_observations(sim)))


def test_a_layout_3_policy_is_refused_without_its_fields(tmp_path):
    path, _ = _layout_3_policy(tmp_path)
    pol = LearnedPolicy(path)
    sc = preset("di-formation")
    sim = BatchSimulator(sc, 1)
    sim.reset(seed=0)
    with pytest.raises(ValueError, match="observations of width 25, expected 28 .layout 3"):
        pol(local_observations(sim))
    with pytest.raises(ValueError, match="obs_layout"):
        pol.reset(1, sc.replace(channel={"ack": True}))
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["obs_layout"] = {**layout(history=True), "version": 4}
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="field 'obs_layout' is .* which does not match"):
        LearnedPolicy(path)


def test_a_family_run_with_history_writes_a_layout_3_policy_that_runs_on_another_N(tmp_path):
    pytest.importorskip("torch")
    from etc_marl.cli import main

    fam_file = tmp_path / "small.json"
    fam_file.write_text(json.dumps(small_family(T=0.3).to_dict()))
    out = tmp_path / "run"
    argv = ["train-family", "--scenario", str(fam_file), "--out", str(out), "--horizon", "3", "--history"]
    argv += ["--dagger-iterations", "1", "--dagger-draws", "1", "--generations", "1", "--population", "1"]
    assert main([*argv, "--draws", "1", "--pool", "2", "--validation-draws", "1"]) == 0
    pol = LearnedPolicy(out / "policy.npz")
    assert pol.history and pol.meta["obs_layout"] == layout(history=True)
    assert LearnedPolicy(out / "dagger" / "policy.npz").history
    big = small_family(T=0.3, N=(8, 8)).draw(1)
    rec = run_draws(pol, [big], [7])[0]
    assert rec.messages >= big.N and np.isfinite(rec.P_T)
