"""Experiment of docs/RESULTS.md: behaviour cloning of Theorem 1's trigger, then PPO fine-tuning (broadcast mode).

    python examples/bc_warm_start.py di-formation 0.0 0.01     # scenario, the teacher's η, λ

Clones AnalyticTrigger(η) on 3 episodes' worth of its own observations (64 episodes × 6 agents), then runs
PPO (lr 5e-5, no entropy bonus) for 4 × 300 000 agent-steps, evaluating each stage on the 20 held-out
seeds. Writes runs/bc_<scenario>_*.npz policies. Needs the rl extra.
"""

import sys
import time
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import PPO

from etc_marl import preset
from etc_marl.baselines import AnalyticTrigger, LearnedPolicy
from etc_marl.compare import HELD_OUT_SEED
from etc_marl.envs.sb3 import SharedPolicyVecEnv
from etc_marl.evaluation import evaluate
from etc_marl.training import DEFAULTS, export_policy


def report(label: str, path: Path, sc, t0: float) -> None:
    s = evaluate(LearnedPolicy(path), sc, range(HELD_OUT_SEED, HELD_OUT_SEED + 20))
    print(f"{label}: R_com {s.mean['r_com']:.2f} %  P(q,T) {s.mean['P_T']:.3e}  P_tail {s.mean['P_tail']:.3e}  "
          f"({time.time() - t0:.0f} s)", flush=True)


def main(scenario: str, eta: float, lam: float) -> None:
    torch.set_num_threads(1)
    Path("runs").mkdir(exist_ok=True)
    sc = preset(scenario)
    venv = SharedPolicyVecEnv(sc, num_envs=64, action_mode="broadcast", lam=lam, reward_mode="local", w_e=1.0)
    venv.seed(123)
    obs = venv.reset()
    teacher = AnalyticTrigger(eta)
    teacher.reset(64, sc)
    xs, ys = [], []
    for _ in range(3 * (sc.num_slots - 1)):
        a = teacher(obs.reshape(64, sc.N, -1)).reshape(-1).astype(np.int64)
        xs.append(obs.copy())
        ys.append(a)
        venv.step_async(a)
        obs, _, _, _ = venv.step_wait()
    X = torch.as_tensor(np.concatenate(xs))
    Y = torch.as_tensor(np.concatenate(ys))
    print(f"{len(X)} samples, teacher's broadcast rate {Y.float().mean().item():.4f}", flush=True)
    kw = {**DEFAULTS, "learning_rate": 5e-5, "ent_coef": 0.0, "n_steps": 64}
    kw["batch_size"] = min(kw["batch_size"], kw["n_steps"] * venv.num_envs)
    model = PPO("MlpPolicy", venv, seed=0, verbose=0, device="cpu", **kw)
    opt = torch.optim.Adam(model.policy.parameters(), lr=1e-3)
    for epoch in range(8):
        for idx in torch.randperm(len(X)).split(4096):
            loss = -model.policy.get_distribution(X[idx]).log_prob(Y[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            probs = model.policy.get_distribution(X[:20000]).distribution.probs
            acc = (probs.argmax(-1) == Y[:20000]).float().mean().item()
        print(f"behaviour cloning epoch {epoch}: loss {loss.item():.4f}, agreement {acc:.4f}", flush=True)
    meta = {"action_mode": "broadcast", "obs_normalization": "symlog", "lam": lam, "eta_max": venv.core.eta_max,
            "scenario": sc.to_dict(), "seed": 0}
    t0 = time.time()
    report("after cloning", export_policy(model, f"runs/bc_{scenario}_init", meta), sc, t0)
    for chunk in range(4):
        model.learn(300_000, reset_num_timesteps=False)
        report(f"PPO {model.num_timesteps:,} steps", export_policy(model, f"runs/bc_{scenario}_{chunk}", meta), sc, t0)


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]))
