"""Throughput of the environments, beside their peers measured in the same run.

1. ``formation_v0.parallel_env()`` env-steps/s (N = 6, DI, accurate estimator, always-0 actions, resets
   included) beside PettingZoo MPE's simple spread ``parallel_env(N=6)`` (random actions, episodes of the same
   length) when mpe2 is installed: ``mpe2.simple_spread_v4`` (mpe2 >= 1.2) or ``mpe2.simple_spread_v3``
   (earlier), the output says which ran. Target: ≥ 10× MPE.
2. ``SharedPolicyVecEnv`` agent-steps/s at B = 64, 256 and 1024 (B·N sub-envs, random actions, autoresets
   included), wall and per CPU second, beside the same loop reading every info each step as SB3's PPO does (the
   infos are built when first read, D62) and the BatchSimulator alone with the same decisions (the env's
   overhead). Target: ≥ 3 M agent-steps/s at B = 1024.
3. stable-baselines3 PPO fps (``model.learn`` timesteps / wall s, torch.set_num_threads(1)) on
   ``SharedPolicyVecEnv`` (B = 64: 384 sub-envs) beside PPO on the SuperSuit path of the same ParallelEnv
   (``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1(..., base_class="stable_baselines3")``, 64
   copies: 384 sub-envs). The time ``learn`` spends collecting rollouts (env + policy inference) is
   reported apart from the total, since PPO's gradient steps cost both paths the same. Target: ≥ 10×.
   SuperSuit's ConcatVecEnv has no ``seed()``, so ``PPO(..., seed=0)`` fails on that path; it is then run
   without a seed and the output says so.

Run: ``python benchmarks/bench_envs.py [--quick] [--json] [--only shared]`` (``--only shared``: part 2 alone).
The machine's load average is printed before and after: other jobs on the machine lower every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numba
import numpy as np

import etc_marl
from etc_marl.envs import formation_v0

N = 6
DI = etc_marl.preset("di-formation").replace(estimator="accurate")  # T = 2 s: 199 steps per episode
EPISODE_STEPS = DI.num_slots - 1


def loadavg() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        return []


def _timed_loop(step, min_seconds: float, every: int = 64) -> tuple[int, float]:
    """Call ``step()`` until ``min_seconds`` have passed (checking the clock every ``every`` calls)."""
    n, _, elapsed = _timed_loop_cpu(step, min_seconds, every)
    return n, elapsed


def _timed_loop_cpu(step, min_seconds: float, every: int = 64) -> tuple[int, float, float]:
    """As :func:`_timed_loop`, also returning the process's CPU seconds (steadier on a shared machine)."""
    n = 0
    start, cpu = time.perf_counter(), time.process_time()
    while True:
        for _ in range(every):
            step()
        n += every
        elapsed = time.perf_counter() - start
        if elapsed >= min_seconds:
            return n, time.process_time() - cpu, elapsed


def bench_parallel_env(min_seconds: float) -> dict:
    env = formation_v0.parallel_env(scenario=DI)
    env.reset(seed=0)
    zeros = dict.fromkeys(env.possible_agents, 0)

    def step():
        if not env.agents:
            env.reset()
        env.step(zeros)

    _timed_loop(step, 0.2)  # warm-up
    n, s = _timed_loop(step, min_seconds)
    return {"env_steps_per_s": n / s, "agent_steps_per_s": n * N / s, "steps": n, "seconds": s}


#: MPE's simple spread, newest first: mpe2 1.2 renamed simple_spread_v3 to simple_spread_v4.
MPE_SPREAD = ("simple_spread_v4", "simple_spread_v3")


def find_mpe() -> tuple[object | None, str]:
    """(the simple-spread module, its name) or (None, why there is none)."""
    import importlib

    try:
        mpe2 = importlib.import_module("mpe2")
    except ImportError:
        return None, "mpe2 not installed"
    for name in MPE_SPREAD:
        try:
            return importlib.import_module(f"mpe2.{name}"), f"mpe2.{name}"
        except ModuleNotFoundError as err:
            if err.name != f"mpe2.{name}":  # the module exists but one of its imports is missing
                return None, f"mpe2.{name} cannot be imported ({err})"
    version = getattr(mpe2, "__version__", "?")
    return None, f"mpe2 {version} has none of {', '.join(MPE_SPREAD)}"


def bench_mpe(min_seconds: float) -> dict:
    """simple spread's env-steps/s; ``{"env": None, "skipped": why}`` when it cannot run."""
    module, name = find_mpe()
    if module is None:
        return {"env": None, "skipped": name}
    env = module.parallel_env(N=N, max_cycles=EPISODE_STEPS)
    env.reset(seed=0)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(i)

    def step():
        if not env.agents:
            env.reset()
        env.step({a: env.action_space(a).sample() for a in env.agents})

    _timed_loop(step, 0.2)
    n, s = _timed_loop(step, min_seconds)
    return {
        "env": name,
        "env_steps_per_s": n / s,
        "agent_steps_per_s": n * N / s,
        "steps": n,
        "seconds": s,
        "max_cycles": EPISODE_STEPS,
    }


def bench_shared(B: int, min_seconds: float) -> dict | None:
    try:
        from etc_marl.envs.sb3 import SharedPolicyVecEnv
    except ImportError:
        return None
    env = SharedPolicyVecEnv(DI, num_envs=B)
    env.seed(0)
    env.reset()
    pool = np.random.default_rng(0).integers(0, 2, size=(16, B * N))
    k = [0]

    def step():
        env.step(pool[k[0] & 15])
        k[0] += 1

    def step_reading():  # as SB3's collect_rollouts: every info read (_update_info_buffer), which builds them (D62)
        infos = env.step(pool[k[0] & 15])[3]
        for info in infos:
            info.get("episode")
        k[0] += 1

    _timed_loop(step, 0.2, 8)
    n, c, s = _timed_loop_cpu(step, min_seconds, 8)
    nr, cr, sr = _timed_loop_cpu(step_reading, min_seconds, 8)
    return {
        "B": B,
        "sub_envs": B * N,
        "agent_steps_per_s": n * B * N / s,
        "agent_steps_per_cpu_s": n * B * N / c,
        "vec_steps_per_s": n / s,
        "steps": n,
        "seconds": s,
        "reading_infos_agent_steps_per_s": nr * B * N / sr,
        "reading_infos_agent_steps_per_cpu_s": nr * B * N / cr,
        "parallel_kernel": bool(env.core.sim.parallel),
    }


def bench_simulator(B: int, min_seconds: float) -> dict:
    """The BatchSimulator alone with the same random decisions: what SharedPolicyVecEnv adds to it."""
    sim = etc_marl.BatchSimulator(DI, B)
    sim.reset(seed=0)
    pool = np.random.default_rng(0).integers(0, 2, size=(16, B, N)).astype(np.bool_)
    k = [0]

    def step():
        if sim.done:
            sim.reset(seed=k[0])
        sim.step(pool[k[0] & 15])
        k[0] += 1

    _timed_loop(step, 0.2, 8)
    n, c, s = _timed_loop_cpu(step, min_seconds, 8)
    return {
        "B": B,
        "agent_slots_per_s": n * B * N / s,
        "agent_slots_per_cpu_s": n * B * N / c,
        "parallel_kernel": bool(sim.parallel),
    }


def _ppo_fps(make_env, cfg: dict, rollouts: int, seed: int | None) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    class Collect(BaseCallback):
        """Wall time spent in rollout collection (env steps + policy inference)."""

        def __init__(self):
            super().__init__()
            self.seconds = 0.0
            self._t = 0.0

        def _on_rollout_start(self) -> None:
            self._t = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.seconds += time.perf_counter() - self._t

        def _on_step(self) -> bool:
            return True

    torch.set_num_threads(1)
    env = make_env()
    model = PPO("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **cfg)
    per_rollout = cfg["n_steps"] * env.num_envs
    model.learn(per_rollout)  # warm-up: first rollout and update
    cb = Collect()
    start = time.perf_counter()
    model.learn(rollouts * per_rollout, callback=cb, reset_num_timesteps=True)
    wall = time.perf_counter() - start
    steps = model.num_timesteps
    env.close()
    return {
        "sub_envs": env.num_envs,
        "timesteps": steps,
        "seconds": wall,
        "fps": steps / wall,
        "collect_seconds": cb.seconds,
        "collect_fps": steps / cb.seconds,
        "seeded": seed is not None,
    }


def bench_ppo(cfg: dict, rollouts: int, B: int = 64) -> dict | None:
    try:
        from etc_marl.envs.sb3 import SharedPolicyVecEnv
    except ImportError:
        return None
    out = {
        "config": cfg,
        "rollouts": rollouts,
        "shared": _ppo_fps(lambda: SharedPolicyVecEnv(DI, num_envs=B), cfg, rollouts, seed=0),
    }
    try:
        import supersuit as ss
    except ImportError:
        out["supersuit"] = None
        return out

    def make_ss():
        v = ss.pettingzoo_env_to_vec_env_v1(formation_v0.parallel_env(scenario=DI))
        return ss.concat_vec_envs_v1(v, B, num_cpus=0, base_class="stable_baselines3")

    try:
        out["supersuit"] = _ppo_fps(make_ss, cfg, rollouts, seed=0)
    except AttributeError as err:  # ConcatVecEnv has no seed(): PPO(seed=...) cannot run on that path
        out["supersuit_seed_error"] = f"{type(err).__name__}: {err}"
        out["supersuit"] = _ppo_fps(make_ss, cfg, rollouts, seed=None)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--only", choices=("all", "shared"), default="all", help="'shared': SharedPolicyVecEnv alone")
    ap.add_argument("--n-steps", type=int, default=16, help="PPO n_steps (default 16)")
    ap.add_argument("--batch-size", type=int, default=1024, help="PPO batch_size (default 1024)")
    ap.add_argument("--n-epochs", type=int, default=4, help="PPO n_epochs (default 4)")
    ap.add_argument("--rollouts", type=int, default=None, help="PPO rollouts timed (default 4, 2 with --quick)")
    args = ap.parse_args()
    min_s = 0.5 if args.quick else 3.0
    rollouts = args.rollouts or (2 if args.quick else 4)
    say = (lambda *a, **k: None) if args.json else (lambda *a, **k: print(*a, **k, flush=True))

    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numba_threads": numba.config.NUMBA_NUM_THREADS,
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "loadavg_start": loadavg(),
    }
    say(f"load average at start: {meta['loadavg_start']}  ({meta['cpus']} CPUs, numba threads {meta['numba_threads']})")

    ours = bench_parallel_env(min_s) if args.only == "all" else None
    if ours is not None:
        say(f"formation_v0.parallel_env (DI accurate, N=6)  env-steps/s {ours['env_steps_per_s']:>10,.0f}")
    mpe = bench_mpe(min_s) if ours is not None else {"env": None, "skipped": "--only shared"}
    ratio_mpe = None
    if mpe["env"] is None:
        say(f"{mpe['skipped']}: MPE comparison skipped")
    else:
        ratio_mpe = ours["env_steps_per_s"] / mpe["env_steps_per_s"]
        say(f"{mpe['env']} (N=6, random actions)   env-steps/s {mpe['env_steps_per_s']:>10,.0f}")
        say(f"  ratio formation_v0 / MPE: {ratio_mpe:.1f}x  (target >= 10x)")

    shared = [r for r in (bench_shared(B, min_s) for B in (64, 256, 1024)) if r is not None]
    if not shared:
        say("stable-baselines3 not installed: SharedPolicyVecEnv and PPO skipped")
    for r in shared:
        sim = bench_simulator(r["B"], min_s)
        r["simulator_agent_slots_per_s"] = sim["agent_slots_per_s"]
        r["simulator_agent_slots_per_cpu_s"] = sim["agent_slots_per_cpu_s"]
        say(
            f"SharedPolicyVecEnv B={r['B']:5d} ({r['sub_envs']} sub-envs)  agent-steps/s "
            f"{r['agent_steps_per_s']:>12,.0f}  per CPU s {r['agent_steps_per_cpu_s']:>12,.0f}"
            + ("  (target >= 3,000,000)" if r["B"] == 1024 else "")
        )
        say(
            f"  the same, every info read each step (as PPO)  agent-steps/s "
            f"{r['reading_infos_agent_steps_per_s']:>12,.0f}  "
            f"per CPU s {r['reading_infos_agent_steps_per_cpu_s']:>12,.0f}"
        )
        say(
            f"  BatchSimulator alone, same decisions        agent-slots/s {sim['agent_slots_per_s']:>12,.0f}  "
            f"per CPU s {sim['agent_slots_per_cpu_s']:>12,.0f}  "
            f"(env/simulator {r['agent_steps_per_s'] / sim['agent_slots_per_s']:.0%} wall, "
            f"{r['agent_steps_per_cpu_s'] / sim['agent_slots_per_cpu_s']:.0%} CPU, "
            f"{'threaded' if sim['parallel_kernel'] else 'serial'} kernel)"
        )

    cfg = {"n_steps": args.n_steps, "batch_size": args.batch_size, "n_epochs": args.n_epochs}
    ppo = bench_ppo(cfg, rollouts) if shared and args.only == "all" else None
    ratio_ppo = ratio_collect = None
    if ppo is not None:
        sh, su = ppo["shared"], ppo["supersuit"]
        say(f"PPO {cfg}, {rollouts} rollouts timed, torch threads 1")
        say(
            f"  SharedPolicyVecEnv B=64 ({sh['sub_envs']} sub-envs)  fps {sh['fps']:>9,.0f}   "
            f"collection fps {sh['collect_fps']:>10,.0f}   ({sh['collect_seconds'] / sh['seconds']:.0%} of wall "
            f"in collection)"
        )
        if su is None:
            say("  supersuit not installed: SuperSuit path skipped")
        else:
            note = "" if su["seeded"] else "  [run WITHOUT seed: " + ppo["supersuit_seed_error"] + "]"
            say(
                f"  SuperSuit path, 64 copies ({su['sub_envs']} sub-envs)  fps {su['fps']:>9,.0f}   "
                f"collection fps {su['collect_fps']:>10,.0f}   ({su['collect_seconds'] / su['seconds']:.0%} "
                f"of wall in collection){note}"
            )
            ratio_ppo = sh["fps"] / su["fps"]
            ratio_collect = sh["collect_fps"] / su["collect_fps"]
            say(
                f"  ratio SharedPolicyVecEnv / SuperSuit: fps {ratio_ppo:.1f}x (target >= 10x), "
                f"collection {ratio_collect:.1f}x"
            )

    meta["loadavg_end"] = loadavg()
    say(f"load average at end: {meta['loadavg_end']}")
    if args.json:
        print(
            json.dumps(
                {
                    "meta": meta,
                    "parallel_env": ours,
                    "mpe": mpe,
                    "ratio_vs_mpe": ratio_mpe,
                    "shared_vec_env": shared,
                    "ppo": ppo,
                    "ppo_fps_ratio": ratio_ppo,
                    "ppo_collection_ratio": ratio_collect,
                },
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
