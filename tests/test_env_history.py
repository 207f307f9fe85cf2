"""Observation layout 3 (D64) in the environments: ``history=True`` gives every form the history fields."""

import json

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test
from test_observation_history import _layout_3_policy  # tests/ is on the path (pytest prepend mode)

from etc_marl import preset
from etc_marl.analysis.episodes import run_episodes
from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.core.observation import HISTORY_FIELDS, OBS_DIM, OBS_DIM_HISTORY, local_observations
from etc_marl.envs import formation_v0
from etc_marl.envs.core import FormationBatch
from etc_marl.envs.gym_env import FormationGymEnv
from etc_marl.envs.spaces import clip_observations

LOSSY = {"kind": "bernoulli", "p_loss": 0.3}


def _decisions(rng, B, N):
    return rng.random((B, N)) < 0.2


def test_the_history_view_is_layout_1_followed_by_the_observers_history_fields():
    """Slot after slot: the first 25 entries are the layout-1 view of the same run, the rest are what
    local_observations(sim, history=True) computes for it, clipped as every form clips."""
    sc = preset("di-formation").replace(T=0.3)
    plain, hist = FormationBatch(sc, 3), FormationBatch(sc, 3, history=True)
    assert (plain.obs_dim, hist.obs_dim) == (OBS_DIM, OBS_DIM_HISTORY)
    o1, o3 = plain.reset(seed=7), hist.reset(seed=7)
    rng = np.random.default_rng(0)
    heard = set()
    for _ in range(12):
        assert o3.shape == (3, sc.N, OBS_DIM_HISTORY) and o3.dtype == np.float32
        np.testing.assert_array_equal(o3[..., :OBS_DIM], o1)
        np.testing.assert_array_equal(o3, clip_observations(local_observations(hist.sim, history=True), "symlog"))
        heard.update(np.unique(o3[..., OBS_DIM]).tolist())
        a = _decisions(rng, 3, sc.N)
        o1, r1, *_ = plain.step(a)
        o3, r3, *_ = hist.step(a)
        np.testing.assert_array_equal(r3, r1)  # the view changes, the system does not
    assert len(heard) > 1  # heard_min moved: the fields are not a constant the test would pass on
    g = hist.sim.graphs
    degrees = np.diff(g.nbr_ptr[0]).astype(np.float64)  # |N_i| of episode 0 (the preset: every episode's graph)
    degree = o3[..., OBS_DIM + [name for name, _ in HISTORY_FIELDS].index("degree")]
    np.testing.assert_array_equal(degree, np.repeat(np.float32(np.log1p(degrees))[None], 3, axis=0))


def test_every_form_declares_the_wider_space_and_passes_its_checker():
    from gymnasium.utils.env_checker import check_env

    sc = preset("di-formation").replace(T=0.2)
    par = formation_v0.parallel_env(scenario=sc, history=True)
    assert par.observation_space(par.possible_agents[0]).shape == (OBS_DIM_HISTORY,)
    parallel_api_test(par, num_cycles=15)
    env = FormationGymEnv(scenario=sc, history=True)
    assert env.observation_space.shape == (sc.N * OBS_DIM_HISTORY,)
    check_env(env, skip_render_check=True)
    vec = gym.make_vec("etc_marl/Formation-v0", num_envs=2, scenario=sc, history=True)
    assert vec.single_observation_space.shape == (sc.N * OBS_DIM_HISTORY,)
    obs, _ = vec.reset(seed=1)
    assert obs.shape == (2, sc.N * OBS_DIM_HISTORY)
    vec.close()


def test_the_sb3_vecenv_takes_history_too():
    pytest.importorskip("stable_baselines3")  # the rl extra: README's test command runs without it
    from etc_marl.envs.sb3 import SharedPolicyVecEnv

    sc = preset("di-formation").replace(T=0.2)
    shared = SharedPolicyVecEnv(sc, num_envs=2, history=True)
    assert shared.observation_space.shape == (OBS_DIM_HISTORY,)
    assert shared.reset().shape == (2 * sc.N, OBS_DIM_HISTORY)


def test_history_is_refused_over_a_lossy_channel_and_must_be_a_bool():
    sc = preset("di-formation")
    with pytest.raises(ValueError, match="history: scenario .* channel kind 'bernoulli'.* expected a perfect channel"):
        FormationBatch(sc.replace(channel=LOSSY), 1, history=True)
    with pytest.raises(ValueError, match="history: scenario .* delay 2"):
        formation_v0.parallel_env(scenario=sc.replace(channel={"kind": "perfect", "delay": 2}), history=True)
    with pytest.raises(ValueError, match="history: got 'yes', expected True or False"):
        FormationBatch(sc, 1, history="yes")
    FormationBatch(sc.replace(channel=LOSSY), 1)  # without the history fields a lossy channel is fine


def test_a_layout_3_policy_runs_in_the_episode_driver_and_a_layout_1_one_does_not_change(tmp_path):
    """run_episodes (the preset comparison's and simulate's driver) gives a layout-3 policy its fields, and a
    layout-1 policy still its 25."""
    path, src = _layout_3_policy(tmp_path)
    sc = preset("di-formation").replace(T=0.5)
    for file, width in ((path, OBS_DIM_HISTORY), (src, OBS_DIM)):
        pol = LearnedPolicy(file)
        seen = []
        head = pol.head
        pol.head = lambda obs, head=head, seen=seen: seen.append(obs.shape[-1]) or head(obs)
        ep = run_episodes(pol, sc, [3, 4])
        assert set(seen) == {width} and len(seen) == sc.num_slots - 1
        assert np.isfinite(ep.P).all() and ep.broadcast[0].all()


def test_ppo_trained_with_history_exports_layout_3(tmp_path):
    pytest.importorskip("stable_baselines3")
    from etc_marl.core.observation import layout
    from etc_marl.learning.training import train

    out = train("di-formation", timesteps=1000, num_envs=2, out=tmp_path / "run", progress=False, seed=0, history=True)
    pol = LearnedPolicy(out)
    assert pol.history and pol.obs_dim == OBS_DIM_HISTORY
    assert json.loads(out.with_suffix(".json").read_text())["obs_layout"] == layout(history=True)
    ep = run_episodes(pol, preset("di-formation").replace(T=0.3), [0])
    assert np.isfinite(ep.P).all()
