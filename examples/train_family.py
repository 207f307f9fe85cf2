"""Reproduce the shipped family policies (etc_marl/baselines/shipped/FAMILY-local*.npz).

    python examples/train_family.py [--only FAMILY ...] [--out runs/family] [--ship]

One local triggering policy per family, trained by the family recipe (``etc-marl train-family``,
etc_marl.learning.family_recipe; docs/DECISIONS.md D42, D43):

* ``di-formation-family``: the lookahead teacher distilled with DAgger into an MLP (``OUT/dagger/``),
  then the evolution strategy against the periodic schedule as good on each training draw. (The same search
  held at P ≤ 3 × always-broadcast's, ``--max-error 3``, was not shipped: it did not beat the baselines,
  docs/RESULTS.md.)
* ``ss-formation-family`` and ``ss-gusts``: the evolution strategy started from the DI family's DAgger
  student (``--init``): the teacher on the ship costs 3× the DI's, and the observation is normalised, so
  the DI student is a usable start.
* ``ss-formation-family`` is an ensemble of three such runs (``--seed 0``, ``1``, ``2``, each in ``OUT/seed-S/``):
  one wider MLP whose logits are the mean of theirs (``OUT/ensemble.npz``, ``python -m etc_marl.learning.ensemble``,
  D71), then 30 generations of the evolution strategy on its members' blocks (``--keep-zeros``, D72; ``OUT/es/``).

The exact command, seed, agent-steps and wall time are in each policy's sidecar (NAME.json). With --ship the
results are copied into etc_marl/baselines/shipped/, where ``etc-marl compare --scenario FAMILY`` finds them.
Needs the rl extra (torch, for the DAgger fit): pip install torch==2.13.0 ".[rl]".
"""

import argparse
import shutil
from pathlib import Path

from etc_marl.cli import main as cli
from etc_marl.learning.ensemble import export_ensemble

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "etc_marl" / "baselines" / "shipped"

# name → (family, extra flags, training seeds: one run, or an ensemble of one run per seed); the DI run comes
# first: the others start from its DAgger student
RUNS = {
    "di-formation-family-local": ("di-formation-family", [], [0]),
    "ss-formation-family-local": ("ss-formation-family", ["--init", "{di}/dagger/policy.npz"], [0, 1, 2]),
    "ss-gusts-local": ("ss-gusts", ["--init", "{di}/dagger/policy.npz"], [0]),
}
# an ensemble's own search (D72): flags of the run from OUT/ensemble.npz into OUT/es/
ENSEMBLE_SEARCH = {"ss-formation-family-local": ["--keep-zeros", "--seed", "1", "--generations", "30"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", choices=list(RUNS), help="the policies to train (default: all)")
    ap.add_argument("--out", default="runs/family", help="parent folder of the runs")
    ap.add_argument("--ship", action="store_true", help="copy the results into etc_marl/baselines/shipped/")
    args = ap.parse_args()
    out = Path(args.out)
    di = out / "di-formation-family-local"
    for name in args.only or list(RUNS):
        fam, extra, seeds = RUNS[name]
        run = out / name
        flags = [x.format(di=di) for x in extra]
        if len(seeds) == 1:
            cli(["train-family", "--scenario", fam, "--out", str(run), *flags])
        else:  # an ensemble (D71): one run per seed, their mean logit as one policy
            runs = [run / f"seed-{s}" for s in seeds]
            for s, r in zip(seeds, runs, strict=True):
                cli(["train-family", "--scenario", fam, "--out", str(r), "--seed", str(s), *flags])
            ens = export_ensemble([r / "policy.npz" for r in runs], run / "ensemble.npz").path
            search = ["--out", str(run / "es"), "--init", str(ens), *ENSEMBLE_SEARCH[name]]
            cli(["train-family", "--scenario", fam, *search])
            for suffix in (".npz", ".json"):
                shutil.copyfile(run / "es" / f"policy{suffix}", run / f"policy{suffix}")
        if args.ship:
            for suffix in (".npz", ".json"):
                shutil.copyfile(run / f"policy{suffix}", SHIPPED / f"{name}{suffix}")


if __name__ == "__main__":
    main()
