"""Reproduce the shipped learned policies (etc_marl/policies/): PPO in eta mode on SharedPolicyVecEnv.

    python examples/train_ppo.py [--scenario di-formation] [--lambdas 0.003,0.03] [--out runs/shipped]

Each run writes runs/.../<mode>_lam<λ>/policy.npz + policy.json (the sidecar records the command, the seed,
the git revision, the timesteps and the wall time). Copy them to etc_marl/policies/<scenario>-eta-lam<λ>.*
to ship them. Needs the rl extra: pip install torch==2.13.0 ".[rl]".
"""

import argparse
import shutil
from pathlib import Path

from etc_marl.training import train_front


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="di-formation")
    ap.add_argument("--lambdas", default="0.003,0.03")
    ap.add_argument("--timesteps", type=int, default=600_000)
    ap.add_argument("--out", default="runs/shipped")
    ap.add_argument("--ship", action="store_true", help="copy the policies into etc_marl/policies/")
    args = ap.parse_args()
    lams = tuple(float(x) for x in args.lambdas.split(","))
    paths = train_front(args.scenario, lams, ("eta",), Path(args.out) / args.scenario, timesteps=args.timesteps,
                        num_envs=64, seed=0, reward_mode="local", env_kwargs={"w_e": 1.0})
    for lam, p in zip(lams, paths, strict=True):
        print(p)
        if args.ship:
            dst = Path(__file__).resolve().parents[1] / "etc_marl" / "policies" / f"{args.scenario}-eta-lam{lam:g}"
            shutil.copy(p, dst.with_suffix(".npz"))
            shutil.copy(p.with_suffix(".json"), dst.with_suffix(".json"))


if __name__ == "__main__":
    main()
