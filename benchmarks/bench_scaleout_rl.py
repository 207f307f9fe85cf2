"""Scale-out into the MARL libraries: RLlib and TorchRL/BenchMARL throughput (docs/PERFORMANCE.md, "RLlib and
TorchRL").

Two sections, each a function ``NAME_section(args=None) -> dict`` in ``benchmarks/bench_scaleout.py``'s
``SECTIONS`` (which runs them; run as a script, this file runs those two through it):

* ``rllib`` — PPO on the new API stack with one shared policy (:func:`etc_marl.envs.rllib.ppo_config`) on the
  DI formation (T = 2 s, 199 decisions per episode), at 0 env runners (sampling in the driver, whose torch runs
  with its default thread count, then with one thread) and at 2 (remote runners, one sub-env each, torch at
  one thread there: RLlib's setting); env steps sampled per wall second of ``algo.train()`` (sampling and the
  PPO update), and per second of RLlib's own sampling timer where it reports one. The first iteration (numba's
  compile-cache load in each runner, torch's warm-up) is not timed.
* ``torchrl`` — the native batched :class:`etc_marl.envs.torchrl.FormationEnv` at B = 1 and B = 64 against
  TorchRL's ``PettingZooWrapper(formation_v0.parallel_env())`` (one episode per object), env steps per
  second of ``env.rollout(..., break_when_any_done=False)`` with random actions (resets included); then
  BenchMARL's MAPPO on the native env (60 episodes per batch, 6 000 frames per iteration, BenchMARL's default
  MLPs): env steps per second of the whole run (collection plus the update) and of its collection alone.

Env steps are slots of one episode (each holds N = 6 agent steps). Run: ``python
benchmarks/bench_scaleout_rl.py [--sections rllib,torchrl] [--quick] [--json]`` with the ray extra (rllib) and
the torchrl extra (torchrl); a section whose library is missing is reported as skipped. The load average is
printed before and after each section: the machine is shared, so compare ratios within one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import tempfile
import time

import etc_marl

DI = etc_marl.preset("di-formation")  # T = 2 s: 199 decisions per episode


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _defaults(args: argparse.Namespace | None) -> argparse.Namespace:
    return args if args is not None else argparse.Namespace(quick=False)


def rllib_section(args: argparse.Namespace | None = None) -> dict:
    """RLlib PPO env-steps/s at 0 and 2 env runners (module docstring)."""
    if importlib.util.find_spec("ray") is None:
        return {"skipped": "ray is not installed: pip install 'etc_marl[ray]'"}
    import ray
    import torch

    from etc_marl.envs.rllib import ppo_config

    args = _defaults(args)
    iters = 2 if args.quick else 4
    batch = 2000
    out: dict = {"load_before": load(), "train_batch_size": batch, "timed_iterations": iters}
    ray.init(num_cpus=3, include_dashboard=False, log_to_driver=False)  # 2 runners + slack for the driver
    try:
        threads = torch.get_num_threads()
        for label, runners, torch_threads in (("0", 0, threads), ("0_torch1", 0, 1), ("2", 2, threads)):
            torch.set_num_threads(torch_threads)  # the driver's; RLlib's remote runners set their own (1)
            config = ppo_config(
                DI, num_env_runners=runners, seed=0, train_batch_size=batch, minibatch_size=500, num_epochs=2
            )
            algo = config.build_algo()
            try:
                algo.train()  # not timed: compile-cache load in the runners, torch's first passes
                steps, wall, sampling = 0, 0.0, 0.0
                for _ in range(iters):
                    start = time.perf_counter()
                    result = algo.train()
                    wall += time.perf_counter() - start
                    steps += int(result["env_runners"]["num_env_steps_sampled"])
                    sampling += float(result.get("timers", {}).get("env_runner_sampling_timer", float("nan")))
            finally:
                algo.stop()
            row = {
                "env_steps": steps,
                "env_steps_per_s": steps / wall,
                "sampling_env_steps_per_s": steps / sampling if sampling > 0 else None,
                "driver_torch_threads": torch.get_num_threads(),
            }
            out[f"runners_{label}"] = row
            print(
                f"rllib  {runners} env runners, driver torch {row['driver_torch_threads']} threads: "
                f"{row['env_steps_per_s']:8.0f} env-steps/s over train() ({steps} env steps), sampling alone "
                f"{row['sampling_env_steps_per_s'] or float('nan'):8.0f}",
                flush=True,
            )
    finally:
        ray.shutdown()
        torch.set_num_threads(threads)
    out["ratio_0_torch1_to_0"] = out["runners_0_torch1"]["env_steps_per_s"] / out["runners_0"]["env_steps_per_s"]
    out["ratio_2_to_0"] = out["runners_2"]["env_steps_per_s"] / out["runners_0"]["env_steps_per_s"]
    out["load_after"] = load()
    print(
        f"rllib  0 runners with the driver's torch at 1 thread / at {threads}: {out['ratio_0_torch1_to_0']:.1f}x; "
        f"2 runners / 0 runners: {out['ratio_2_to_0']:.2f}x   (load {out['load_before']} -> "
        f"{out['load_after']})",
        flush=True,
    )
    return out


def _rollout_rate(env, steps: int, batch: int, repeats: int) -> float:
    """Env steps per second of ``env.rollout(steps)`` with random actions (the best of ``repeats``)."""
    env.rollout(5, break_when_any_done=False)  # warm
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        env.rollout(steps, break_when_any_done=False)
        best = max(best, batch * steps / (time.perf_counter() - start))
    return best


def torchrl_section(args: argparse.Namespace | None = None) -> dict:
    """TorchRL native against PettingZooWrapper env-steps/s, and BenchMARL MAPPO on the native env."""
    if importlib.util.find_spec("torchrl") is None:
        return {"skipped": "torchrl is not installed: pip install 'etc_marl[torchrl]'"}
    import torch
    from torchrl.envs import PettingZooWrapper

    from etc_marl.envs import formation_v0
    from etc_marl.envs.torchrl import FormationEnv

    args = _defaults(args)
    torch.set_num_threads(1)
    repeats = 2 if args.quick else 3
    out: dict = {"load_before": load()}
    wrapper = PettingZooWrapper(
        formation_v0.parallel_env(scenario=DI), return_state=True, categorical_actions=True, seed=0
    )
    out["wrapper"] = _rollout_rate(wrapper, 400, 1, repeats)
    out["native_B1"] = _rollout_rate(FormationEnv(DI, 1, seed=0), 400, 1, repeats)
    out["native_B64"] = _rollout_rate(FormationEnv(DI, 64, seed=0), 400, 64, repeats)
    out["ratio_native_B1_to_wrapper"] = out["native_B1"] / out["wrapper"]
    out["ratio_native_B64_to_wrapper"] = out["native_B64"] / out["wrapper"]
    print(
        f"torchrl PettingZooWrapper: {out['wrapper']:8.0f} env-steps/s; native B=1 {out['native_B1']:8.0f} "
        f"({out['ratio_native_B1_to_wrapper']:.1f}x); native B=64 {out['native_B64']:8.0f} "
        f"({out['ratio_native_B64_to_wrapper']:.0f}x)",
        flush=True,
    )
    if importlib.util.find_spec("benchmarl") is not None:
        out["mappo"] = m = _mappo(12_000 if args.quick else 24_000)
        print(
            f"torchrl BenchMARL MAPPO on the native env: {m['env_steps_per_s']:8.0f} env-steps/s ({m['frames']} "
            f"frames in {m['seconds']:.1f} s, collection and update); collection alone "
            f"{m['collection_env_steps_per_s'] or float('nan'):8.0f}",
            flush=True,
        )
    out["load_after"] = load()
    print(f"torchrl (load {out['load_before']} -> {out['load_after']})", flush=True)
    return out


def _mappo(frames: int) -> dict:
    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from etc_marl.envs.benchmarl import formation_task

    config = ExperimentConfig.get_from_yaml()
    config.max_n_frames = frames
    config.on_policy_collected_frames_per_batch = 6000
    config.on_policy_n_envs_per_worker = 60
    config.on_policy_n_minibatch_iters = 4
    config.on_policy_minibatch_size = 400
    config.evaluation = config.render = config.create_json = config.checkpoint_at_end = False
    config.loggers = []
    config.save_folder = tempfile.mkdtemp(prefix="bench_mappo_")
    exp = Experiment(
        task=formation_task(DI),
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=config,
    )
    timers: list[dict] = []  # BenchMARL's per-iteration timers, read off its logger call
    log = exp.logger.log

    def keep(values: dict, step: int | None = None) -> None:
        if "timers/collection_time" in values:
            timers.append(values)
        log(values, step=step)

    exp.logger.log = keep
    start = time.perf_counter()
    exp.run()
    seconds = time.perf_counter() - start
    collection = sum(t["timers/collection_time"] for t in timers)
    return {
        "frames": exp.total_frames,
        "seconds": seconds,
        "env_steps_per_s": exp.total_frames / seconds,
        "collection_env_steps_per_s": exp.total_frames / collection if collection > 0 else None,
    }


if __name__ == "__main__":  # bench_scaleout.py runs every scale-out section; here its two RL ones by default
    import sys

    from bench_scaleout import main

    given = any(a.startswith("--sections") for a in sys.argv[1:])
    main(sys.argv[1:] if given else ["--sections", "rllib,torchrl", *sys.argv[1:]])
