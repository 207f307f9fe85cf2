"""RLlib on formation_v0 (etc_marl.envs.rllib): seeds per env runner, samples from 2 runners, threads left alone.

Runs where the ray extra is installed (CI's second virtual environment); skipped elsewhere.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

import ray  # noqa: E402
from ray.rllib.env.env_context import EnvContext  # noqa: E402

import etc_marl  # noqa: E402
from etc_marl.envs import formation_v0  # noqa: E402
from etc_marl.envs.rllib import SHARED_POLICY, FormationMultiAgentEnv, ppo_config, runner_seed  # noqa: E402

SHORT = etc_marl.preset("di-formation").replace(T=0.5)  # 49 decisions: episodes end inside an iteration


def test_an_env_built_by_hand_takes_the_seed_it_is_given():
    env = FormationMultiAgentEnv({"scenario": SHORT, "lam": 0.05})
    par = formation_v0.parallel_env(scenario=SHORT, lam=0.05)
    obs, _ = env.reset(seed=7)
    ref, _ = par.reset(seed=7)
    assert env.seeds == [7]
    assert env.agents == par.agents == env.possible_agents
    for a in ref:
        np.testing.assert_array_equal(obs[a], ref[a])
    actions = {a: i % 2 for i, a in enumerate(env.agents)}
    step = env.step(actions)
    ref_step = par.step(actions)
    assert step[1] == ref_step[1]
    assert step[2]["__all__"] is False and step[3]["__all__"] is False
    np.testing.assert_array_equal(env.state(), par.state())


def test_rllibs_overlapping_seeds_become_distinct_episode_seeds():
    # RLlib seeds sub-env i of runner w with config.seed + w + i: runners 1 and 2 with two sub-envs each get
    # 1, 2, 2, 3 from seed 0, so two sub-envs would run the same episodes all along
    rllib = [(0 + w + i, w) for w in (1, 2) for i in (0, 1)]
    assert len({s for s, _ in rllib}) == 3
    derived = [runner_seed(s, w) for s, w in rllib]
    assert len(set(derived)) == 4
    assert all(0 <= s < 2**63 for s in derived)
    assert derived == [runner_seed(s, w) for s, w in rllib]  # a function of the config seed: reproducible
    env = FormationMultiAgentEnv(EnvContext({"scenario": SHORT}, worker_index=2))
    env.reset(seed=2)
    assert env.seeds == [runner_seed(2, 2)]
    env.reset()  # later resets draw from the stream the derived seed started
    assert env.seeds == [runner_seed(2, 2)]


def _probe_threads(runner):
    """Inside an env runner: build and step a fresh env; torch's thread count before and after, numba's layer."""
    import torch
    from numba.np.ufunc import parallel

    before = torch.get_num_threads()
    env = FormationMultiAgentEnv(EnvContext({"scenario": SHORT}, worker_index=runner.worker_index))
    env.reset(seed=0)
    env.step({a: 1 for a in env.agents})
    return before, torch.get_num_threads(), bool(parallel._is_initialized)


@pytest.mark.slow
def test_two_env_runners_train_two_iterations_with_samples_and_distinct_seeds():
    ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False)
    try:
        config = ppo_config(
            SHORT,
            num_env_runners=2,
            num_envs_per_env_runner=2,
            seed=0,
            train_batch_size=200,
            minibatch_size=100,
            num_epochs=1,
            hidden=(16,),
        )
        assert config.policies.keys() == {SHARED_POLICY}
        algo = config.build_algo()
        try:
            for _ in range(2):
                result = algo.train()
                assert result["env_runners"]["num_env_steps_sampled"] > 0
            # each sub-env's seeded resets: RLlib's env check (seed 42), then its first training reset
            seeds = algo.env_runner_group.foreach_env_runner(
                lambda r: [e.unwrapped.seeds[-1] for e in r.env.envs], local_env_runner=False
            )
            threads = algo.env_runner_group.foreach_env_runner(_probe_threads, local_env_runner=False)
        finally:
            algo.stop()
    finally:
        ray.shutdown()
    flat = [s for runner in seeds for s in runner]
    assert len(flat) == 4 and len(set(flat)) == 4
    assert sorted(flat) == sorted(runner_seed(0 + w + i, w) for w in (1, 2) for i in (0, 1))
    for before, after, layer in threads:
        assert after == before and not layer


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": True}, "seed"),
        ({"num_env_runners": -1}, "num_env_runners"),
        ({"train_batch_size": 0}, "train_batch_size"),
    ],
)
def test_ppo_config_names_a_bad_argument(kwargs, field):
    with pytest.raises(ValueError, match=f"^{field}: got"):
        ppo_config(SHORT, **kwargs)
