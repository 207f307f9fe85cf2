"""Reproduce the shipped learned policies (etc_marl/policies/): PPO in eta mode on SharedPolicyVecEnv.

    python examples/train_ppo.py [--only NAME ...] [--out runs/shipped] [--ship]

Each policy is one `etc-marl train` run (the exact command, seed, git revision, timesteps and wall time
are in its sidecar, etc_marl/policies/NAME.json); this script runs them all, and with --ship copies the
results into etc_marl/policies/. Needs the rl extra: pip install torch==2.13.0 ".[rl]".
"""

import argparse
import shutil
from pathlib import Path

from etc_marl.cli import main as cli

COMMON = ["--action-mode", "eta", "--timesteps", "600000", "--num-envs", "64", "--seed", "0",
          "--reward-mode", "local", "--w-e", "1.0"]
SHIPPED = {
    "di-formation-eta-lam0.003": ["--scenario", "di-formation", "--lambda", "0.003", "--eta-space", "raw"],
    "di-formation-eta-lam0.03": ["--scenario", "di-formation", "--lambda", "0.03", "--eta-space", "raw"],
    "di-formation-eta-lam0.1": ["--scenario", "di-formation", "--lambda", "0.1", "--eta-space", "raw"],
    "ss-formation-eta-lam0.001": ["--scenario", "ss-formation", "--lambda", "0.001", "--eta-space", "unit"],
    "ss-formation-eta-lam0.03": ["--scenario", "ss-formation", "--lambda", "0.03", "--eta-space", "unit"],
    "di-tracking-eta-lam0.003": ["--scenario", "di-tracking", "--lambda", "0.003", "--eta-space", "raw"],
    "di-tracking-eta-lam0.03": ["--scenario", "di-tracking", "--lambda", "0.03", "--eta-space", "raw"],
}


def run() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(SHIPPED))
    ap.add_argument("--out", default="runs/shipped")
    ap.add_argument("--ship", action="store_true", help="copy the policies into etc_marl/policies/")
    args = ap.parse_args()
    dest = Path(__file__).resolve().parents[1] / "etc_marl" / "policies"
    for name in args.only or sorted(SHIPPED):
        out = Path(args.out) / name
        if cli(["train", *SHIPPED[name], *COMMON, "--out", str(out), "--resume"]) != 0:
            raise SystemExit(f"training {name} failed")
        if args.ship:
            shutil.copy(out / "policy.npz", dest / f"{name}.npz")
            shutil.copy(out / "policy.json", dest / f"{name}.json")


if __name__ == "__main__":
    run()
