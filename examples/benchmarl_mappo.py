"""BenchMARL's MAPPO on formation_v0's native batched TorchRL env (etc_marl.envs.torchrl, etc_marl.envs.benchmarl).

    pip install 'etc_marl[torchrl]'
    python examples/benchmarl_mappo.py --frames 60000 --lam 0.05
    python examples/benchmarl_mappo.py --scenario di-gusts --team-size 6 --algorithm ippo
    python examples/benchmarl_mappo.py --algorithm masac --action-mode eta

One policy shared by the agents (parameter sharing, the paper's setting: every agent runs the same trigger on
its own local view); MAPPO's and MASAC's critics read the global state, IPPO's each agent's own observation.
BenchMARL writes its CSV logs under ``--out``.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import torch
from benchmarl.algorithms import IppoConfig, MappoConfig, MasacConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models.mlp import MlpConfig

from etc_marl.envs.benchmarl import formation_task

ALGORITHMS = {"mappo": MappoConfig, "ippo": IppoConfig, "masac": MasacConfig}


def experiment(
    scenario: str = "di-formation",
    *,
    algorithm: str = "mappo",
    frames: int = 60_000,
    frames_per_batch: int = 6_000,
    num_envs: int = 60,
    minibatch_size: int = 400,
    epochs: int = 4,
    seed: int = 0,
    out: str | None = None,
    team_size: int | None = None,
    action_mode: str = "broadcast",
    **env_kwargs,
) -> Experiment:
    """A BenchMARL experiment of ``algorithm`` on ``scenario`` (a preset, scenario file or family)."""
    task = formation_task(scenario, action_mode=action_mode, team_size=team_size, **env_kwargs)
    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = frames
    frames_per_batch = min(frames_per_batch, frames)  # a short run is one batch, not a whole default one
    config.on_policy_collected_frames_per_batch = frames_per_batch
    config.on_policy_n_envs_per_worker = num_envs  # episodes in the one batched env
    config.on_policy_n_minibatch_iters = epochs
    config.on_policy_minibatch_size = minibatch_size
    config.off_policy_collected_frames_per_batch = frames_per_batch
    config.off_policy_n_envs_per_worker = num_envs
    config.off_policy_n_optimizer_steps = epochs
    config.off_policy_train_batch_size = minibatch_size
    config.lr = 3e-4
    config.evaluation = False
    config.render = False
    config.loggers = ["csv"]
    config.create_json = False
    config.checkpoint_at_end = False
    config.save_folder = out or tempfile.mkdtemp(prefix="benchmarl_")
    return Experiment(
        task=task,
        algorithm_config=ALGORITHMS[algorithm].get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=seed,
        config=config,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="di-formation", help="preset, scenario file or family")
    parser.add_argument("--team-size", type=int, default=None, help="N, for a family whose N varies")
    parser.add_argument("--algorithm", choices=sorted(ALGORITHMS), default="mappo")
    parser.add_argument("--action-mode", choices=["broadcast", "eta"], default="broadcast")
    parser.add_argument("--frames", type=int, default=60_000, help="env steps (slots of one episode) in all")
    parser.add_argument("--num-envs", type=int, default=60, help="episodes stepped together")
    parser.add_argument("--lam", type=float, default=0.05, help="message penalty λ")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="BenchMARL's folder (default: a temporary one)")
    args = parser.parse_args()
    torch.set_num_threads(1)  # small MLPs: one thread each for torch and the simulator on a small machine
    exp = experiment(
        args.scenario,
        algorithm=args.algorithm,
        frames=args.frames,
        num_envs=args.num_envs,
        seed=args.seed,
        out=args.out,
        team_size=args.team_size,
        action_mode=args.action_mode,
        lam=args.lam,
    )
    start = time.perf_counter()
    exp.run()
    seconds = time.perf_counter() - start
    print(
        f"{exp.total_frames} frames in {seconds:.1f} s ({exp.total_frames / seconds:.0f} env steps/s); "
        f"mean return {exp.mean_return:.3f}; logs in {exp.folder_name}"
    )


if __name__ == "__main__":
    main()
