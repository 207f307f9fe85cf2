"""The native batched TorchRL env (etc_marl.envs.torchrl.FormationEnv) and its BenchMARL task.

Runs where the torchrl extra is installed (CI's torchrl virtual environment); skipped elsewhere.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import etc_marl  # noqa: E402
from etc_marl.envs import formation_v0  # noqa: E402
from etc_marl.envs.actions import ActionError  # noqa: E402
from etc_marl.envs.core import FormationBatch  # noqa: E402
from etc_marl.envs.torchrl import FormationEnv  # noqa: E402
from etc_marl.scenario import ScenarioError  # noqa: E402
from etc_marl.util.seeding import SeedStream  # noqa: E402

SHORT = etc_marl.preset("di-formation").replace(T=0.2)  # 19 decisions


def _alternating(env: FormationEnv, t: int) -> TensorDict:
    """A fixed action for slot t: agent i broadcasts when (i + t) % 3 == 0."""
    bits = (torch.arange(env.N)[None, :].expand(env.B, env.N) + t) % 3 == 0
    return TensorDict({("agents", "action"): bits.long()}, batch_size=env.batch_size)


@pytest.mark.parametrize("B", [1, 64])
def test_check_env_specs(B):
    env = FormationEnv("di-formation", num_envs=B, seed=0)
    check_env_specs(env)
    assert env.batch_size == (B,)
    assert env.observation_spec["agents", "observation"].shape == (B, 6, 25)
    assert env.full_action_spec["agents", "action"].shape == (B, 6)
    assert env.full_reward_spec["agents", "reward"].shape == (B, 6, 1)
    assert env.full_done_spec["done"].shape == (B, 1)
    assert env.observation_spec["state"].shape == (B, 4 * 6 * 2 + 1)


def test_check_env_specs_eta_mode_and_its_bound():
    env = FormationEnv("ss-formation", num_envs=4, seed=0, action_mode="eta")
    check_env_specs(env)
    spec = env.full_action_spec["agents", "action"]
    assert spec.shape == (4, 6, 1) and float(spec.space.high.max()) <= env.core.eta_max
    env.reset()
    bad = TensorDict({("agents", "action"): torch.full((4, 6, 1), 2.0 * env.core.eta_max)}, batch_size=env.batch_size)
    with pytest.raises(ActionError, match="agent 0 of episode 0"):
        env.step(bad)


def test_the_first_episode_is_formation_v0s_episode_bit_for_bit():
    env = FormationEnv("di-formation", num_envs=1, seed=11)
    par = formation_v0.parallel_env(scenario="di-formation")
    td = env.reset()
    obs, _ = par.reset(seed=11)
    for t in range(5):
        np.testing.assert_array_equal(td["agents", "observation"][0].numpy(), np.stack(list(obs.values())))
        np.testing.assert_array_equal(td["state"][0].numpy(), par.state())
        action = _alternating(env, t)
        td = env.step(td.update(action))["next"]
        bits = action["agents", "action"][0].tolist()
        obs, rew, *_ = par.step({a: bits[i] for i, a in enumerate(par.agents)})
        np.testing.assert_array_equal(td["agents", "reward"][0, :, 0].numpy(), np.float32(list(rew.values())))


def test_same_seed_same_rollout_and_another_seed_another():
    def rollout(seed):
        env = FormationEnv(SHORT, num_envs=3, seed=seed)
        torch.manual_seed(0)  # the random actions
        return env.rollout(45, break_when_any_done=False)  # two partial resets per episode on the way

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert (a == b).all()
    assert not torch.equal(a["next", "agents", "observation"], c["next", "agents", "observation"])
    assert int(a["next", "done"].sum()) == 3 * 2  # each of the 3 episodes ended twice (19 decisions each)


def test_partial_reset_restarts_the_masked_episodes_only_with_seeds_from_the_stream():
    env = FormationEnv("di-formation", num_envs=4, seed=3)
    td = env.reset()
    for t in range(3):
        td = env.step(td.update(_alternating(env, t)))["next"]
    before = td["agents", "observation"].clone()
    mask = torch.tensor([[True], [False], [True], [False]])
    # TorchRL's contract: the current tensordict and the mask; reset() fills in the masked episodes
    out = env.reset(td.clone().set("_reset", mask))
    # what the env itself reports for the episodes not masked is their current state, too
    assert env.core.steps.tolist() == [0, 3, 0, 3]
    np.testing.assert_array_equal(env.core.observations()[[1, 3]], before[[1, 3]].numpy())
    # the episodes not masked go on unchanged
    torch.testing.assert_close(out["agents", "observation"][[1, 3]], before[[1, 3]], rtol=0, atol=0)
    # the masked ones restarted with the next seeds of the stream that set_seed(3) started
    stream = SeedStream()
    stream.reset(3, 1)
    seeds = stream.draw(2)
    for row, seed in zip([0, 2], seeds, strict=True):
        ref = FormationBatch("di-formation", 1)
        np.testing.assert_array_equal(out["agents", "observation"][row].numpy(), ref.reset(seed)[0])
    assert not out["done"].any()


def test_a_finished_episode_stepped_before_its_reset_is_held():
    env = FormationEnv(SHORT, num_envs=2, seed=0)
    td = env.reset()
    for t in range(env.max_cycles):
        td = env.step(td.update(_alternating(env, t)))["next"]
    assert td["truncated"].all() and td["done"].all()
    held = env.step(td.update(_alternating(env, 0)))["next"]
    torch.testing.assert_close(held["agents", "observation"], td["agents", "observation"], rtol=0, atol=0)
    assert held["done"].all() and not held["agents", "reward"].any()


def test_state_holds_every_agents_q_qd_estimates_and_P():
    env = FormationEnv("ss-formation", num_envs=3, seed=0)
    td = env.reset()
    for b in range(3):
        np.testing.assert_array_equal(td["state"][b].numpy(), env.core.state(b))


@pytest.mark.parametrize("B", [0, -1, 2.0, True])
def test_a_bad_batch_size_is_named(B):
    with pytest.raises(ValueError, match="^num_envs: got"):
        FormationEnv("di-formation", num_envs=B)


def test_a_family_whose_team_size_varies_runs_at_the_team_size_given():
    with pytest.raises(ScenarioError, match="team_size=N"):
        FormationEnv("di-gusts", num_envs=4)
    env = FormationEnv("di-gusts", num_envs=4, team_size=5, seed=0)
    check_env_specs(env)
    assert env.N == 5 and env.observation_spec["agents", "observation"].shape == (4, 5, 25)
    assert {sc.N for sc in env.core.scenarios} == {5}


def _benchmarl_experiment(algorithm, tmp_path, **task_kwargs):
    from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from etc_marl.envs.benchmarl import formation_task

    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = 400
    config.on_policy_collected_frames_per_batch = config.off_policy_collected_frames_per_batch = 200
    config.on_policy_n_envs_per_worker = config.off_policy_n_envs_per_worker = 4
    config.on_policy_n_minibatch_iters = config.off_policy_n_optimizer_steps = 2
    config.on_policy_minibatch_size = config.off_policy_train_batch_size = 100
    config.evaluation = config.render = config.create_json = config.checkpoint_at_end = False
    config.loggers = []
    config.save_folder = str(tmp_path)
    algo = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}[algorithm]
    small = MlpConfig.get_from_yaml()
    small.num_cells = [16]
    return Experiment(
        task=formation_task(SHORT, **task_kwargs),
        algorithm_config=algo.get_from_yaml(),
        model_config=small,
        critic_model_config=small,
        seed=0,
        config=config,
    )


def test_benchmarl_mappo_smoke_run(tmp_path):
    pytest.importorskip("benchmarl")
    exp = _benchmarl_experiment("mappo", tmp_path, lam=0.05)
    assert exp.state_spec is not None and exp.state_spec["state"].shape == (4 * 6 * 2 + 1,)
    assert not exp.continuous_actions  # the broadcast bit
    exp.run()
    assert exp.total_frames == 400 and exp.n_iters_performed == 2
    assert np.isfinite(exp.mean_return)


@pytest.mark.slow
@pytest.mark.parametrize(("algorithm", "mode"), [("ippo", "broadcast"), ("masac", "eta"), ("mappo", "eta")])
def test_benchmarl_ippo_masac_and_the_eta_mode_run(algorithm, mode, tmp_path):
    pytest.importorskip("benchmarl")
    exp = _benchmarl_experiment(algorithm, tmp_path, action_mode=mode)
    assert exp.continuous_actions == (mode == "eta")
    exp.run()
    assert exp.total_frames == 400 and np.isfinite(exp.mean_return)
