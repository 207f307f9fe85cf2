"""Training throughput on this machine. PPO: agent-steps/s of SB3 PPO on SharedPolicyVecEnv for B = 64 and
256 episodes (× N = 6 agents), torch.set_num_threads(1). The family recipe (etc_marl.learning.family_recipe):
agent-steps/s of one evolution-strategy generation (17 copies × 8 draws of di-formation-family, every copy
and draw of one team size in one simulator) and of the lookahead teacher labelling one DAgger draw.
Run: ``python benchmarks/bench_training.py [--family-only]``."""

from __future__ import annotations

import os
import platform
import sys
import time

import numpy as np
import torch
from stable_baselines3 import PPO

from etc_marl.envs.sb3 import SharedPolicyVecEnv
from etc_marl.learning.training import DEFAULTS


def family_recipe() -> None:
    from etc_marl.baselines.teacher import LookaheadTeacher
    from etc_marl.core.observation import OBS_DIM
    from etc_marl.learning.dagger import collect
    from etc_marl.learning.evolution import EVOLUTION_SEED, evaluate_population
    from etc_marl.scenario.families import family

    fam = family("di-formation-family")
    sizes = [OBS_DIM, 64, 64, 1]
    w = np.random.default_rng(0).normal(0, 0.1, sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:], strict=True)))
    seeds = list(range(EVOLUTION_SEED, EVOLUTION_SEED + 8))
    scs = fam.draws(seeds)
    evaluate_population(w[None], sizes, scs[:1], seeds[:1])  # warm up (numba compile)
    copies = w + 0.05 * np.random.default_rng(1).standard_normal((17, w.size))
    start = time.perf_counter()
    res = evaluate_population(copies, sizes, scs, seeds)
    dt = time.perf_counter() - start
    print(
        f"evolution generation (17 copies x 8 draws, N {sorted({s.N for s in scs})}): {dt:6.1f} s, "
        f"{res['agent_steps'] / dt:>10,.0f} agent-steps/s",
        flush=True,
    )
    start = time.perf_counter()
    obs, _, counts = collect(scs[:1], seeds[:1], LookaheadTeacher(0.01, 40, "never"), None)
    dt = time.perf_counter() - start
    print(
        f"teacher labelling one draw (N = {scs[0].N}, T = {scs[0].T} s, H = 40): {dt:6.1f} s, "
        f"{counts['agent_steps'] / dt:>10,.0f} labelled agent-steps/s",
        flush=True,
    )


def main() -> None:
    torch.set_num_threads(1)
    family_recipe()
    if "--family-only" in sys.argv:
        return
    for B in (64, 256):
        venv = SharedPolicyVecEnv("di-formation", num_envs=B)
        kwargs = {**DEFAULTS, "batch_size": min(DEFAULTS["batch_size"], DEFAULTS["n_steps"] * venv.num_envs)}
        model = PPO("MlpPolicy", venv, seed=0, verbose=0, device="cpu", **kwargs)
        model.learn(DEFAULTS["n_steps"] * venv.num_envs)  # warm up (numba compile, first rollout)
        steps = 4 * DEFAULTS["n_steps"] * venv.num_envs
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        dt = time.perf_counter() - start
        print(
            f"PPO on SharedPolicyVecEnv B={B:4d} (x{venv.N} agents = {venv.num_envs} sub-envs): "
            f"{steps / dt:>10,.0f} agent-steps/s",
            flush=True,
        )
    print(
        {
            "date": time.strftime("%Y-%m-%d"),
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "torch": torch.__version__,
        }
    )


if __name__ == "__main__":
    main()
