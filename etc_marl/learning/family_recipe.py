"""The recipe that trains one local triggering policy for a whole scenario family (``etc-marl train-family``).

Two stages, each resumable in its own folder under ``out``:

1. ``out/dagger/`` — the privileged lookahead teacher (:mod:`etc_marl.baselines.teacher`) distilled into a
   local MLP with DAgger (:mod:`etc_marl.learning.dagger`): a student that already broadcasts when the
   transient calls for it. Skipped when ``init`` names a policy to start from, or ``init_period`` asks for
   the since-rule (periodic on agent i's own clock, D44) as the start, or in the eta action mode (D45).
2. ``out/evolution/`` — that student fine-tuned with the evolution strategy of
   :mod:`etc_marl.learning.evolution` on the family's own yardstick: on each training draw, its messages
   against those the periodic schedule as good on that draw needs.
3. ``out/refine/`` (with ``refine_generations``) — the search continued from stage 2's policy against the
   cheapest of every deployable rule as good (D46). It must start past stage 2: from a student that is worse
   than every rule, the search falls onto "never", which is its own cheapest rule as good (cost 0, a flat
   plateau for the ranks).

The policy is ``out/policy.npz`` + ``out/policy.json`` (the evolution stage's best on the validation
draws), a :class:`etc_marl.baselines.learned.LearnedPolicy`: local observation only, any team size.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Literal

from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.learning.dagger import DaggerConfig, distil
from etc_marl.learning.evolution import EvolutionConfig, evolve
from etc_marl.util.atomic import atomic_write

__all__ = ["FamilyTrainConfig", "train_family"]


@dataclass
class FamilyTrainConfig:
    """The family recipe's options (``etc-marl train-family``; docs/RESULTS.md reports what they gave)."""

    out: str | None = None
    """run folder (default results/train-FAMILY); resumes the stages already written"""
    seed: int = 0
    """seed of the training draws, the teacher's data and the search (the same seed gives the same policy)"""
    init: str | None = None
    """a broadcast-mode policy .npz to fine-tune instead of distilling the teacher first"""
    init_period: int | None = None
    """start the search from the local rule "broadcast K slots after my last broadcast" (periodic(K) on agent
    i's own clock) instead of the teacher's student (D44; default: the student)"""
    action_mode: Literal["broadcast", "eta"] = "broadcast"
    """"eta": the policy sets agent i's Theorem 1 threshold η each slot, searched from the analytic trigger
    at init_eta (no teacher stage; D45)"""
    init_eta: float = 1.25
    """the eta mode's start: Theorem 1's condition at this η on every agent"""
    kappa: float = 0.01
    """the teacher's κ: a message must lower the team's lookahead P by this fraction"""
    horizon: int = 40
    """the teacher's lookahead in slots"""
    dagger_iterations: int = 3
    """DAgger iterations (the first runs the teacher itself)"""
    dagger_draws: int = 12
    """training draws per DAgger iteration"""
    dagger_pos_weight: float = 1.0
    """weight of the broadcast class in the student's logistic loss (D66; 1: unweighted, as before)"""
    dagger_calibrate: bool = False
    """after each DAgger fit, move the student's decision threshold so that it broadcasts on as many of the
    pooled states as the teacher does (D66; default: log-odds 0, as before)"""
    dagger_beta: float = 0.0
    """DAgger iteration j >= 1 executes the teacher's decision with probability dagger_beta**j per decision, so the
    visited states include the teacher's (D66; 0: the student's alone, as before)"""
    generations: int = 150
    """generations of the evolution strategy"""
    population: int = 8
    """antithetic pairs per generation"""
    draws: int = 8
    """training draws per generation, sampled from the pool"""
    pool: int = 64
    """training draws whose periodic fronts the evolution stage measures against"""
    objective: Literal["periodic", "baselines"] = "periodic"
    """the search's yardstick on each training draw: the periodic schedule as good, or the cheapest of every
    deployable rule as good (periodic, relative, static, analytic, dynamic; D46)"""
    select: Literal["objective", "baselines"] = "objective"
    """which generation is kept: the lowest objective on the validation draws, or ("baselines") the lowest
    median log ratio to the cheapest of every deployable rule as good there (D46)"""
    validation_draws: int = 16
    """validation draws (900 000 + k) the kept generation is chosen on"""
    refine_generations: int = 0
    """a third stage (OUT/refine/): that many more generations from the second stage's policy against the
    cheapest of every deployable rule as good (objective "baselines", D46); 0: none"""
    max_error: float | None = None
    """hold the policy at P_T, P_tail ≤ this × always-broadcast's on each draw (penalised above; default: none)"""
    cap: Literal["draw", "mean"] = "draw"
    """max_error holds each draw's P, or ("mean") the geometric mean of P/always over a generation's draws"""
    average: int = 0
    """keep the mean of the last AVERAGE generations' parameters (validated, and the policy if best there)
    instead of one generation's (0: one generation's, as before)"""
    history: bool = False
    """the policy also observes agent i's history (layout 3, D64): the slots since it last heard a neighbour
    (least and mean over its neighbours) and its degree; default: layout 1, as before"""
    keep_zeros: bool = False
    """the evolution strategy perturbs only the parameters that are nonzero in the start (--init): an ensemble's
    members (etc_marl.learning.ensemble, D71) stay apart, its off-block zeros zero (D72); default: every one"""
    sigma: float = 0.05
    """the evolution strategy's perturbation (parameter units)"""
    lr: float = 0.03
    """the evolution strategy's Adam step size"""

    def dagger(self) -> DaggerConfig:
        return DaggerConfig(
            kappa=self.kappa,
            horizon=self.horizon,
            iterations=self.dagger_iterations,
            draws=self.dagger_draws,
            pos_weight=self.dagger_pos_weight,
            beta=self.dagger_beta,
            calibrate=self.dagger_calibrate,
            seed=self.seed,
            history=self.history,
        )

    def evolution(self, init: str | None, since: bool = True) -> EvolutionConfig:
        return EvolutionConfig(
            objective=self.objective,
            select=self.select,
            validation_draws=self.validation_draws,
            generations=self.generations,
            population=self.population,
            draws=self.draws,
            pool=self.pool,
            max_error=self.max_error,
            cap=self.cap,
            sigma=self.sigma,
            lr=self.lr,
            seed=self.seed,
            init=init,
            init_period=self.init_period if since else None,
            action_mode=self.action_mode,
            init_eta=self.init_eta,
            average=self.average,
            history=self.history,
            keep_zeros=self.keep_zeros,
        )

    def refine(self, init: str) -> EvolutionConfig:
        """The third stage: the second's search continued against every rule (objective "baselines")."""
        return replace(self.evolution(init, since=False), objective="baselines", generations=self.refine_generations)

    def __post_init__(self) -> None:
        r = self.refine_generations
        if isinstance(r, bool) or not isinstance(r, int) or r < 0:
            raise ValueError(f"refine_generations: got {r!r}, expected an integer >= 0")
        w, b = self.dagger_pos_weight, self.dagger_beta
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) or w <= 0:
            raise ValueError(f"dagger_pos_weight: got {w!r}, expected a finite number > 0")
        if isinstance(b, bool) or not isinstance(b, int | float) or not 0.0 <= b <= 1.0:
            raise ValueError(f"dagger_beta: got {b!r}, expected a number in [0, 1]")
        self.dagger()  # each stage validates its own fields, naming them
        self.evolution(self.init or ("" if self.init_period is None else None))


def train_family(family_spec, cfg: FamilyTrainConfig | None = None, log=print) -> LearnedPolicy:
    """Run the recipe (module docstring) on ``family_spec``; returns the exported policy."""
    from etc_marl.analysis.family_compare import as_family
    from etc_marl.util.paths import path_component

    cfg = cfg or FamilyTrainConfig()
    fam = as_family(family_spec)
    out = Path(cfg.out or f"results/train-{path_component(fam.name)}")
    out.mkdir(parents=True, exist_ok=True)
    init = cfg.init
    if init is None and cfg.init_period is None and cfg.action_mode == "broadcast":
        student = distil(fam, out / "dagger", cfg.dagger(), log=log)
        init = str(student.path)
    policy = evolve(fam, out / "evolution", cfg.evolution(init), log=log)
    if cfg.refine_generations > 0:
        policy = evolve(fam, out / "refine", cfg.refine(str(policy.path)), log=log)
    for suffix in (".npz", ".json"):
        shutil.copyfile(policy.path.with_suffix(suffix), (out / "policy").with_suffix(suffix))
    side = out / "policy.json"
    meta = json.loads(side.read_text())
    if cfg.init_period is not None:
        meta["recipe"] = f"family: evolution from the since-rule (period {cfg.init_period})"
    elif cfg.action_mode == "eta" and cfg.init is None:
        meta["recipe"] = f"family: evolution of η from the analytic trigger (η = {cfg.init_eta:g})"
    else:
        meta["recipe"] = "family: dagger + evolution" if cfg.init is None else "family: evolution"
    if cfg.refine_generations > 0:
        meta["recipe"] += " + refinement against every rule"
    meta["family_config"] = asdict(cfg)
    atomic_write(side, json.dumps(meta, indent=2))
    return LearnedPolicy(out / "policy.npz")
