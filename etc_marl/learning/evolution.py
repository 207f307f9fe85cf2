"""Fine-tune a local triggering policy on a family's own yardstick with evolution strategies (numpy only).

The comparison judges a trigger draw by draw, on quantities that span decades across missions: messages,
P(q,T) and P_tail, each relative to always-broadcast on the same draw (D34). PPO's per-slot reward cannot
say that; an episodic, scale-free objective can. Two objectives, each a mean over a generation's draws d:

* ``"periodic"`` (the default, the family recipe's, D43): log(m_d / the messages the periodic schedule as good
  on draw d needs) — P(q,T) and P_tail within 2 %, interpolated log-log over never, the family's periods and
  always, run once for a fixed pool of training draws (``periodic_fronts``); with ``max_error`` a penalty
  holds the policy at P ≤ max_error × always's on each draw;
* ``"baselines"``: the same against the cheapest of every deployable rule as good (periodic, relative, static,
  analytic, dynamic; each interpolated along its knob, ``baseline_fronts``) — the comparison's own first
  test (D43, D46), where periodic alone is not what a policy must beat (the ship: relative thresholds);
* ``"tradeoff"``: log(m_d / m_d^always) + α · (log(P_T,d / P_T,d^always) + log(P_tail,d / P_tail,d^always)),
  α setting the point of the front (larger α buys lower P with more messages).

(m the messages sent.) The objective is minimised with the antithetic evolution strategy of Salimans et al.,
"Evolution strategies as a scalable alternative to reinforcement learning" (2017): 2·population copies
w ± σε_k per generation beside w itself, centred-rank fitness shaping, Adam on the estimated gradient. Each
generation meets other training draws (a sample of the pool, or fresh draws for "tradeoff"), so the policy
is pushed to work on the family, not on a few missions, and all copies of one generation meet the same
draws and seeds (common random numbers).

The policy is an MLP on agent i's local observation (:mod:`etc_marl.core.observation`) with one logit,
exported in the format of :class:`etc_marl.baselines.learned.LearnedPolicy` (broadcast mode): it runs on
any team size, graph and horizon, without torch. Candidates are evaluated batched: episode b of the
simulator runs copy c's parameters on draw d, every copy and draw of one team size in one simulator (D32).

Seeds: the pool is ``family.draw(EVOLUTION_SEED + 100 000·seed + k)``, k < pool (3 000 000 + …; "tradeoff"
draws k = g·draws + j afresh); model selection uses the fixed validation draws 900 000 + k (never the
comparison's held-out 5 000 000 + k, D34). A run
writes ``progress.jsonl`` (one line a generation) and ``state.npz`` (parameters, Adam moments, best so far)
as it goes, and resumes from them.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from etc_marl.analysis.family_compare import as_family, batches
from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.core.action_maps import eta_from_action
from etc_marl.core.metrics import p_tail
from etc_marl.core.observation import OBS_DIM_HISTORY, local_observations, obs_dim
from etc_marl.core.simulator import BatchSimulator
from etc_marl.envs.spaces import clip_observations
from etc_marl.learning.dagger import export_student, log_progress, student_meta
from etc_marl.scenario import Scenario
from etc_marl.util.atomic import atomic_write

__all__ = ["EVOLUTION_SEED", "VALIDATION_SEED", "EvolutionConfig", "evaluate_population", "evolve"]

EVOLUTION_SEED = 3_000_000
VALIDATION_SEED = 900_000
OBJECTIVES = ("periodic", "baselines", "tradeoff")
ACTION_MODES = ("broadcast", "eta")
SELECTIONS = ("objective", "baselines")
CAPS = ("draw", "mean")
#: the exported eta-mode policy's log σ: the search is deterministic, so the policy's sampling is its mean
LOG_STD_ETA = -30.0


@dataclass
class EvolutionConfig:
    """The recipe (each field a flag of ``etc-marl train --recipe evolution``)."""

    objective: str = "periodic"  # "periodic"/"baselines": log(messages / periodic's / any rule's as good), "tradeoff"
    alpha: float = 0.5  # "tradeoff": weight of log P (P_T and P_tail each) against log messages in C(w)
    pool: int = 48  # "periodic": the fixed training draws (periodic front run once), sampled per generation
    max_error: float | None = None  # "periodic": P_T and P_tail above this × always's on a draw are penalised
    generations: int = 60
    population: int = 12  # antithetic pairs per generation (2·population copies)
    draws: int = 8  # training draws per generation
    sigma: float = 0.05  # the perturbation's standard deviation, in parameter units
    lr: float = 0.03  # Adam's step size
    hidden: tuple[int, ...] = (16,)  # hidden layers (tanh) of a policy started from scratch
    validate_every: int = 10  # generations between evaluations on the validation draws
    validation_draws: int = 16
    seed: int = 0
    init: str | None = None  # a LearnedPolicy .npz (broadcast mode) to start from, e.g. a DAgger student
    init_period: int | None = None  # without init: start from "broadcast when K slots passed since my last" (D44)
    cap: str = "draw"  # max_error on each draw's P, or ("mean") on their geometric mean over the draws
    select: str = "objective"  # the validation score kept: the objective's, or "baselines" (D46: median vs every rule)
    action_mode: str = "broadcast"  # "eta": the policy sets agent i's Theorem 1 threshold η each slot (D45)
    eta_max: float = 10.0  # "eta": η ∈ [0, eta_max], from the unit output a ∈ [−1, 1] (clipped)
    init_eta: float = 1.25  # "eta" without init: start from the constant η (the analytic trigger at that η)
    average: int = 0  # validate (and keep) the mean of the last `average` generations' parameters; 0: the last's
    history: bool = False  # the policy reads layout 3: layout 1 + agent i's history fields (D64)
    keep_zeros: bool = False  # perturb only the parameters that are nonzero at the start (an ensemble's blocks, D72)

    def __post_init__(self) -> None:
        k = self.init_period
        if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 2):
            raise ValueError(f"init_period: got {k!r}, expected None or an integer >= 2 (slots)")
        if k is not None and self.init is not None:
            raise ValueError(f"init_period: got {k!r} beside init {self.init!r}, expected one start only")
        if self.max_error is not None and not (
            isinstance(self.max_error, int | float) and math.isfinite(self.max_error) and self.max_error >= 1
        ):
            raise ValueError(f"max_error: got {self.max_error!r}, expected None or a number >= 1 (× always's P)")
        if self.cap not in CAPS:
            raise ValueError(f"cap: got {self.cap!r}, expected one of {CAPS}")
        if self.select not in SELECTIONS:
            raise ValueError(f"select: got {self.select!r}, expected one of {SELECTIONS}")
        if self.select == "baselines" and self.objective == "tradeoff":
            raise ValueError("select: got 'baselines', expected 'objective' with the tradeoff objective")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode: got {self.action_mode!r}, expected one of {ACTION_MODES}")
        if self.action_mode == "eta" and self.init_period is not None:
            raise ValueError(f"init_period: got {self.init_period!r}, expected None in the eta action mode")
        ok = isinstance(self.eta_max, int | float) and not isinstance(self.eta_max, bool) and self.eta_max > 0
        if not ok or not math.isfinite(self.eta_max):
            raise ValueError(f"eta_max: got {self.eta_max!r}, expected a finite number > 0")
        ok = isinstance(self.init_eta, int | float) and not isinstance(self.init_eta, bool)
        if not ok or not 0.0 <= self.init_eta <= self.eta_max:
            raise ValueError(f"init_eta: got {self.init_eta!r}, expected a number in [0, eta_max = {self.eta_max}]")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: got {self.objective!r}, expected one of {OBJECTIVES}")
        a = self.average
        if isinstance(a, bool) or not isinstance(a, int) or a < 0:
            raise ValueError(f"average: got {a!r}, expected an integer >= 0 (generations averaged; 0: none)")
        for name in ("generations", "population", "draws", "validate_every", "validation_draws", "pool"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: got {v!r}, expected an integer >= 1")
        for name in ("alpha", "sigma", "lr"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: got {v!r}, expected a finite number > 0")


# -- parameters as one flat vector ---------------------------------------------------------------------
def _shapes(sizes: Sequence[int]) -> list[tuple[tuple[int, int], tuple[int]]]:
    return [((b, a), (b,)) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]


def flatten(layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    return np.concatenate([np.concatenate([W.ravel(), b.ravel()]) for W, b in layers])


def unflatten(w: np.ndarray, sizes: Sequence[int]) -> list[tuple[np.ndarray, np.ndarray]]:
    out, k = [], 0
    for ws, bs in _shapes(sizes):
        nW, nb = ws[0] * ws[1], bs[0]
        out.append((w[..., k : k + nW].reshape(*w.shape[:-1], *ws), w[..., k + nW : k + nW + nb]))
        k += nW + nb
    return out


def _one_logit(layers):
    """A LearnedPolicy's two-logit head (logit 1 − logit 0 decides) folded into one logit."""
    W, b = layers[-1]
    return [*layers[:-1], (W[1:2] - W[0:1], b[1:2] - b[0:1])]


def _two_logits(layers):
    W, b = layers[-1]
    return [*layers[:-1], (np.concatenate([np.zeros_like(W), W]), np.concatenate([np.zeros_like(b), b]))]


def _widened(policy: LearnedPolicy, dim: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``policy``'s layers reading observations of width ``dim``: a layout-1 policy (OBS_DIM inputs) started on
    a channel with acknowledgements (layout 2, D40) gets zero weights on the appended fields, so it starts as
    the same decisions; a layout-2 policy cannot start where there is no ack field."""
    W0, b0 = policy.layers[0]
    if W0.shape[1] == dim:
        return policy.layers
    if W0.shape[1] > dim:
        raise ValueError(
            f"init: {policy.path} reads {W0.shape[1]} observation entries (layout 2, channel acknowledgements), "
            f"the family's observation has {dim}: start from a layout-1 policy or train on a channel with ack = true"
        )
    W0 = np.concatenate([W0, np.zeros((W0.shape[0], dim - W0.shape[1]))], axis=1)
    return [(W0, b0), *policy.layers[1:]]


# -- evaluation -------------------------------------------------------------------------------------------
def evaluate_population(
    weights: np.ndarray,
    sizes: Sequence[int],
    scenarios: Sequence[Scenario],
    seeds: Sequence[int],
    eta_max: float | None = None,
) -> dict[str, np.ndarray]:
    """Run every copy ``weights[c]`` [C, P] on every draw (``scenarios[d]`` on ``seeds[d]``), one episode each.

    The copy's one output z decides: broadcast when z > 0, or — with ``eta_max`` (the eta mode) — z is the
    unit action of agent i's threshold η = (clip(z, −1, 1) + 1)·eta_max/2 in Theorem 1's condition.
    Returns messages, P_T and P_tail, each [C, D], and the agent-steps run. Copies of one draw share its
    seed, so they meet the same perturbations."""
    C, D = weights.shape[0], len(scenarios)
    messages = np.zeros((C, D))
    PT = np.zeros((C, D))
    PTail = np.zeros((C, D))
    diverged = np.zeros((C, D), dtype=bool)
    steps = 0
    history = sizes[0] == OBS_DIM_HISTORY  # the copies read layout 3 (D64): their first layer's width says so
    for idx in batches(list(scenarios)):
        rows_c = np.repeat(np.arange(C), len(idx))  # episode b runs copy rows_c[b] on draw rows_d[b]
        rows_d = np.tile(np.asarray(idx), C)
        sim = BatchSimulator([scenarios[d] for d in rows_d], parallel=False)
        sim.reset([int(seeds[d]) for d in rows_d])
        # each episode's layers, W transposed to [B, in, out] for a batched matmul
        layers_t = [(np.ascontiguousarray(W.transpose(0, 2, 1)), b) for W, b in unflatten(weights[rows_c], sizes)]
        S = np.asarray(sim.episode_num_slots)
        P = np.full((int(S.max()), sim.B), np.nan)
        P[0] = sim.P
        sent = sim.delivered.sum(axis=1).astype(np.float64)
        k = 1
        while not sim.done:
            live = ~sim.episode_done
            x = clip_observations(local_observations(sim, "symlog", history=history), "symlog").astype(np.float64)
            for W, b in layers_t[:-1]:
                x = np.tanh(np.matmul(x, W) + b[:, None, :])
            W, b = layers_t[-1]
            z = np.matmul(x, W)[..., 0] + b[:, None, 0]
            send = z > 0.0 if eta_max is None else sim.trigger(eta=eta_from_action(z, eta_max, unit=True))
            sim.step(send & live[:, None], active=live)
            P[k, live] = sim.P[live]
            sent[live] += sim.delivered[live].sum(axis=1)
            steps += int(live.sum()) * sim.N
            k += 1
        for b in range(sim.B):
            c, d = rows_c[b], rows_d[b]
            messages[c, d] = sent[b]
            PT[c, d] = P[S[b] - 1, b]
            PTail[c, d] = p_tail(P[: S[b], b])
            diverged[c, d] = sim.diverged[b]
    return {"messages": messages, "P_T": PT, "P_tail": PTail, "diverged": diverged, "agent_steps": steps}


def objective(res: dict, ref: dict, alpha: float) -> np.ndarray:
    """C per copy [C]: the mean over draws of log messages + α (log P_T + log P_tail), each relative to
    ``ref`` (always-broadcast's [1, D]); a diverged episode costs +inf."""
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.log(res["messages"] / ref["messages"]) + alpha * (
            np.log(res["P_T"] / ref["P_T"]) + np.log(res["P_tail"] / ref["P_tail"])
        )
    c = np.where(res["diverged"] | ~np.isfinite(c), np.inf, c)
    return c.mean(axis=1)


def periodic_fronts(scenarios: Sequence[Scenario], seeds: Sequence[int]) -> dict[str, np.ndarray]:
    """Each draw's periodic front: never (t = 0 only), the family comparison's periods, always —
    messages [Q, D], P_T [Q, D], P_tail [Q, D] (Q schedules)."""
    from etc_marl.analysis.family_compare import FAMILY_PERIODS, run_draws
    from etc_marl.baselines import Always, Never, Periodic

    shortest = min(sc.num_slots for sc in scenarios)
    pols = [Never(), *(Periodic(k) for k in FAMILY_PERIODS if k < shortest), Always()]
    recs = [run_draws(p, list(scenarios), list(seeds)) for p in pols]
    return {
        "messages": np.array([[r.messages for r in rs] for rs in recs], dtype=np.float64),
        "P_T": np.array([[r.P_T for r in rs] for rs in recs]),
        "P_tail": np.array([[r.P_tail for r in rs] for rs in recs]),
    }


#: the rules a "baselines" front holds, each one a front of its own (the comparison's grids, D43, random aside)
FRONT_KINDS = ("periodic", "relative", "static", "analytic", "dynamic")


def baseline_fronts(scenarios: Sequence[Scenario], seeds: Sequence[int]) -> dict[str, np.ndarray]:
    """Each draw's fronts of every deployable rule the comparison judges a learned point against (D43, D46):
    periodic (never, the family's periods and the sparse ones, always), relative (with the sparse σ), static,
    analytic over η and dynamic over θ — messages, P_T, P_tail [Q, D] and ``kind`` [Q] (the index of the
    rule in :data:`FRONT_KINDS`); "always" is the last row."""
    from etc_marl.analysis.family_compare import (
        FAMILY_PERIODS,
        SPARSE_PERIODS,
        SPARSE_RELATIVE_SIGMAS,
        family_grid,
        run_draws,
    )
    from etc_marl.baselines import Always, Never, Periodic, RelativeThreshold

    names = [k for k in FRONT_KINDS if k != "periodic"]
    shortest = min(sc.num_slots for sc in scenarios)
    points = [("periodic", Never()), *(("periodic", Periodic(k)) for k in FAMILY_PERIODS if k < shortest)]
    points += [("periodic", Periodic(k)) for k in SPARSE_PERIODS]
    points += [(label.split(":")[0], make()) for label, make in family_grid(names, scenarios)[1:]]
    points += [("relative", RelativeThreshold(v)) for v in SPARSE_RELATIVE_SIGMAS]
    points.append(("periodic", Always()))
    recs = [run_draws(p, list(scenarios), list(seeds)) for _, p in points]
    return {
        "messages": np.array([[r.messages for r in rs] for rs in recs], dtype=np.float64),
        "P_T": np.array([[r.P_T for r in rs] for rs in recs]),
        "P_tail": np.array([[r.P_tail for r in rs] for rs in recs]),
        "diverged": np.array([[r.diverged for r in rs] for rs in recs]),
        "kind": np.array([FRONT_KINDS.index(k) for k, _ in points]),
    }


def periodic_cost(
    res: dict,
    front: dict,
    cols: np.ndarray,
    max_error: float | None = None,
    reduce: str = "mean",
    cap: str = "draw",
) -> np.ndarray:
    """Per copy [C]: the mean over draws of log(messages / the messages periodic needs to be as good on the
    draw) — P_T and P_tail each within RTOL (family_compare.periodic_budget, log-log between the schedules
    of ``front``'s columns ``cols``). A copy better than always on a draw is measured against always's
    messages; a diverged one costs +inf. With ``max_error``, 2·log(P/(max_error·P_always)) is added for each
    of P_T and P_tail above that level (the search is held at a useful point of the front instead of its
    cheap end, where the ratio to periodic is easiest to win). A front with ``kind`` (:func:`baseline_fronts`)
    is measured against the cheapest of its rules as good, each rule interpolated along its own knob (D46).
    ``reduce="median"``: the median over draws instead of the mean (the comparison's own statistic).
    ``cap="mean"``: the max_error penalty is on the geometric mean of P/(max_error·P_always) over the draws
    (2·log of its excess, for each of P_T and P_tail, added to the result) instead of on each draw."""
    from etc_marl.analysis.family_compare import RTOL, periodic_budget

    C, D = res["messages"].shape
    out = np.zeros((C, D))
    kinds = None  # a "baselines" front: one row mask per rule
    if "kind" in front:
        kinds = [front["kind"] == k for k in np.unique(front["kind"])]
    for d, col in enumerate(cols):
        m, errs = front["messages"][:, col], np.stack([front["P_T"][:, col], front["P_tail"][:, col]])
        for c in range(C):
            if res["diverged"][c, d]:
                out[c, d] = math.inf
                continue
            thresholds = np.array([res["P_T"][c, d], res["P_tail"][c, d]]) * (1.0 + RTOL)
            if kinds is None:
                budget, _ = periodic_budget(m, errs, thresholds)
            else:  # the cheapest rule as good: each rule's front interpolated log-log, the fewest messages
                ok = ~front["diverged"][:, col]
                budget = min(periodic_budget(m[q & ok], errs[:, q & ok], thresholds)[0] for q in kinds)
            out[c, d] = math.log(res["messages"][c, d] / (budget if math.isfinite(budget) else m.max()))
            if max_error is not None and cap == "draw":
                for key in ("P_T", "P_tail"):
                    over = math.log(res[key][c, d] / (max_error * front[key][-1, col]))  # the last schedule: always
                    out[c, d] += 2.0 * max(0.0, over)
    cost = np.median(out, axis=1) if reduce == "median" else out.mean(axis=1)
    if max_error is not None and cap == "mean":
        for key in ("P_T", "P_tail"):
            with np.errstate(divide="ignore", invalid="ignore"):
                over = np.log(res[key] / (max_error * front[key][-1, cols][None, :])).mean(axis=1)
            cost = cost + 2.0 * np.maximum(0.0, np.where(np.isfinite(over), over, np.inf))
    return cost


def _always(scenarios, seeds):
    """Always-broadcast's messages, P_T, P_tail [1, D] (the copies' reference on the same draws)."""
    from etc_marl.analysis.family_compare import run_draws
    from etc_marl.baselines import Always

    recs = run_draws(Always(), list(scenarios), list(seeds))
    return {
        "messages": np.array([[r.messages for r in recs]], dtype=np.float64),
        "P_T": np.array([[r.P_T for r in recs]]),
        "P_tail": np.array([[r.P_tail for r in recs]]),
    }


#: the since-rule's gains: hidden unit 0 is tanh(SINCE_GAIN·(x_since − c)), the logit OUT_GAIN times it
SINCE_GAIN = 4.0
OUT_GAIN = 10.0


def since_rule(sizes: Sequence[int], period: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray]]:
    """An MLP of ``sizes`` (one logit) that is the local rule "broadcast when ``period`` slots have passed since
    my last broadcast" — periodic(``period``) written on agent i's own clock (the observation's ``since``,
    symlog), D44. Hidden unit 0 carries the rule; the other units' input weights are drawn from ``rng``
    (scale 1/√fan-in) and their output weights are 0, so they start silent and the search can bring the
    rest of the observation in. The threshold sits halfway (in symlog) between since = period − 2 and
    period − 1: a decision at since = period − 1 (period slots after the last broadcast) sends."""
    from etc_marl.core.observation import SLICES

    if len(sizes) < 3 or sizes[-1] != 1:
        raise ValueError(f"hidden: got {list(sizes[1:-1])}, expected at least one hidden layer for the since-rule")
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers.append([rng.normal(0.0, 1.0 / math.sqrt(a), (b, a)), np.zeros(b)])
    j = SLICES["since"].start
    c = 0.5 * (math.log1p(period - 2) + math.log1p(period - 1))
    W0, b0 = layers[0]
    W0[0] = 0.0
    W0[0, j] = SINCE_GAIN
    b0[0] = -SINCE_GAIN * c
    for W, b in layers[1:-1]:  # deeper layers pass unit 0 on (tanh of a saturated unit keeps its sign)
        W[0] = 0.0
        W[0, 0] = 3.0
        b[0] = 0.0
    W, b = layers[-1]
    W[:] = 0.0
    W[0, 0] = OUT_GAIN
    b[:] = 0.0
    return [(W, b) for W, b in layers]


def _centred_ranks(x: np.ndarray) -> np.ndarray:
    r = np.empty(x.size)
    r[np.argsort(x, kind="stable")] = np.arange(x.size)
    return r / (x.size - 1) - 0.5


def initial_weights(cfg: EvolutionConfig, dim: int | None = None) -> tuple[list[int], np.ndarray]:
    """The search's start (layer sizes, flat parameters): ``init``'s policy, the since-rule (``init_period``),
    the analytic trigger at ``init_eta`` (eta mode) or a random MLP of ``hidden`` (seeded by ``seed``), reading
    observations of width ``dim`` (default: layout 1's; layout 2's over a channel with acknowledgements, where
    a layout-1 ``init`` is widened with zero weights on the ack field, ``_widened``)."""
    eta = cfg.action_mode == "eta"
    dim = obs_dim(False) if dim is None else dim
    if cfg.init is not None:
        init = LearnedPolicy(cfg.init)
        if init.action_mode != cfg.action_mode:
            raise ValueError(
                f"init: {cfg.init} is an {init.action_mode!r}-mode policy, expected {cfg.action_mode!r} (action_mode)"
            )
        if eta and (init.eta_max != cfg.eta_max or init.meta.get("eta_action") != "unit"):
            raise ValueError(
                f"init: {cfg.init} maps its action onto η ∈ [0, {init.eta_max}] ({init.meta.get('eta_action')!r}), "
                f"expected the unit map onto [0, {cfg.eta_max}] (eta_max)"
            )
        layers = _widened(init, dim) if eta else _one_logit(_widened(init, dim))
        sizes = [dim, *[W.shape[0] for W, _ in layers]]
        w = flatten(layers)
    elif cfg.init_period is not None:
        sizes = [dim, *cfg.hidden, 1]
        w = flatten(since_rule(sizes, cfg.init_period, np.random.default_rng([cfg.seed, 0x1A17])))
    else:
        sizes = [dim, *cfg.hidden, 1]
        rng0 = np.random.default_rng([cfg.seed, 0x1A17])
        w = np.concatenate(
            [
                np.concatenate([rng0.normal(0, 1 / math.sqrt(a), a * b), np.zeros(b)])
                for a, b in zip(sizes[:-1], sizes[1:], strict=True)
            ]
        )
        if eta:  # the analytic trigger at init_eta: the head's weights 0, its bias the unit action of init_eta
            w[-(sizes[-2] + 1) :] = 0.0
            w[-1] = 2.0 * cfg.init_eta / cfg.eta_max - 1.0
    return sizes, w


def evolve(
    family_spec, out: str | Path, cfg: EvolutionConfig | None = None, log: Callable[[str], None] | None = print
) -> LearnedPolicy:
    """Run the evolution strategy of the module docstring; exports the best validated policy to ``out/policy.npz``."""
    cfg = cfg or EvolutionConfig()
    fam = as_family(family_spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    conf = json.loads(json.dumps({"family": fam.to_dict(), "config": asdict(cfg)}))
    conf_file = out / "config.json"
    if conf_file.exists():
        # the same run, perhaps extended: everything but the number of generations must agree
        old = json.loads(conf_file.read_text())
        old["config"]["generations"] = cfg.generations
        # a run written before a field existed ran at that field's default
        defaults = json.loads(json.dumps(asdict(EvolutionConfig())))
        old["config"] = {**{k: defaults[k] for k in conf["config"] if k not in old["config"]}, **old["config"]}
        if old != conf:
            raise ValueError(f"out: {out} holds a run with another family or config; use another folder")
    atomic_write(conf_file, json.dumps(conf, indent=2))
    eta = cfg.action_mode == "eta"
    # layout 2 over a channel with acknowledgements (D40), layout 3 with the history fields (D64)
    dim = obs_dim(fam.draw(VALIDATION_SEED).channel.ack, cfg.history)
    sizes, w = initial_weights(cfg, dim)
    keep = (w != 0.0) if cfg.keep_zeros else None  # from the start's parameters, before any resumed state
    state_file = out / "state.npz"
    run_eta = cfg.eta_max if eta else None
    m = np.zeros_like(w)
    v = np.zeros_like(w)
    gen0, best_w, best_cost, steps = 0, w.copy(), math.inf, 0
    recent = np.zeros((0, w.size))  # the last `average` generations' parameters (their mean is validated)
    if state_file.exists():
        with np.load(state_file) as z:
            w, m, v = z["w"], z["m"], z["v"]
            gen0, best_w, best_cost, steps = int(z["gen"]), z["best_w"], float(z["best_cost"]), int(z["steps"])
            if "recent" in z.files:
                recent = z["recent"]
    val_seeds = list(range(VALIDATION_SEED, VALIDATION_SEED + cfg.validation_draws))
    val_sc = fam.draws(val_seeds)
    periodic = cfg.objective in ("periodic", "baselines")
    fronts = periodic_fronts if cfg.objective == "periodic" else baseline_fronts
    if periodic:
        pool_seeds = list(range(EVOLUTION_SEED + 100_000 * cfg.seed, EVOLUTION_SEED + 100_000 * cfg.seed + cfg.pool))
        pool_sc = fam.draws(pool_seeds)
        front_file = out / ("periodic_front.npz" if cfg.objective == "periodic" else "baseline_front.npz")
        if front_file.exists():
            with np.load(front_file) as z:
                front = {k: z[k] for k in z.files}
        else:
            front = fronts(pool_sc, pool_seeds)
            atomic_write(front_file, lambda fh: np.savez(fh, **front))
        val_file = out / "validation_front.npz"  # kept too: a resumed run does not pay for it again
        every_rule = "baselines" in (cfg.objective, cfg.select)
        if every_rule and val_file.exists():
            with np.load(val_file) as z:
                val_front = {k: z[k] for k in z.files}
        else:
            val_front = (baseline_fronts if every_rule else periodic_fronts)(val_sc, val_seeds)
            if every_rule:
                atomic_write(val_file, lambda fh: np.savez(fh, **val_front))
    else:
        val_ref = _always(val_sc, val_seeds)

    def cost_of(res, ref_or_front, cols=None):
        if periodic:
            return periodic_cost(res, ref_or_front, cols, cfg.max_error, cap=cfg.cap)
        return objective(res, ref_or_front, cfg.alpha)

    def validation_cost(res) -> float:
        if not periodic:
            return float(objective(res, val_ref, cfg.alpha)[0])
        reduce = "median" if cfg.select == "baselines" else "mean"
        return float(periodic_cost(res, val_front, np.arange(len(val_sc)), cfg.max_error, reduce, cfg.cap)[0])

    t0 = time.perf_counter()
    b1, b2 = 0.9, 0.999
    if gen0 == 0 and cfg.objective == "baselines" and cfg.init is not None:
        # a refinement (D46): its start is a candidate too, so that it never returns worse than it began
        val = evaluate_population(w[None], sizes, val_sc, val_seeds, run_eta)
        steps += val["agent_steps"]
        best_cost, best_w = validation_cost(val), w.copy()
        log_progress(out, {"generation": -1, "validation_cost": best_cost, "agent_steps": steps}, log)
    for g in range(gen0, cfg.generations):
        gen_rng = np.random.default_rng([cfg.seed, g, 0xE5])
        if periodic:  # this generation's draws: a sample of the pool, whose periodic fronts are known
            cols = np.sort(gen_rng.choice(cfg.pool, size=min(cfg.draws, cfg.pool), replace=False))
            seeds, scs = [pool_seeds[k] for k in cols], [pool_sc[k] for k in cols]
        else:
            first = EVOLUTION_SEED + 100_000 * cfg.seed + g * cfg.draws
            seeds = list(range(first, first + cfg.draws))
            scs = fam.draws(seeds)
        eps = gen_rng.standard_normal((cfg.population, w.size))
        if keep is not None:  # an ensemble's off-block zeros stay zero: its members stay apart (D72)
            eps = eps * keep
        cands = np.concatenate([w[None], w + cfg.sigma * eps, w - cfg.sigma * eps])
        res = evaluate_population(cands, sizes, scs, seeds, run_eta)
        steps += res["agent_steps"]
        cost = cost_of(res, front, cols) if periodic else cost_of(res, _always(scs, seeds))
        ok = np.isfinite(cost)
        finite = np.where(ok, cost, (cost[ok].max() + 1.0) if ok.any() else 0.0)  # a diverged copy ranks last
        ranks = _centred_ranks(finite[1:])
        plus, minus = ranks[: cfg.population], ranks[cfg.population :]
        grad = ((plus - minus)[:, None] * eps).sum(axis=0) / (2 * cfg.population * cfg.sigma)
        t = g + 1
        m = b1 * m + (1 - b1) * grad
        v = b2 * v + (1 - b2) * grad * grad
        w = w - cfg.lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + 1e-8)
        if cfg.average > 0:  # a Polyak average: one generation's step carries its draws' noise, the mean less
            recent = np.concatenate([recent, w[None]])[-cfg.average :]
        row = {
            "generation": g,
            "train_cost": float(cost[0]),
            "population_median": float(np.median(finite[1:])),
            "agent_steps": steps,
            "wall_s": round(time.perf_counter() - t0, 1),
        }
        if (g + 1) % cfg.validate_every == 0 or g + 1 == cfg.generations:
            kept = recent.mean(axis=0) if cfg.average > 0 else w
            val = evaluate_population(kept[None], sizes, val_sc, val_seeds, run_eta)
            steps += val["agent_steps"]
            vc = validation_cost(val)
            row["validation_cost"] = vc
            if vc < best_cost:
                best_cost, best_w = vc, kept.copy()
        state = {"w": w, "m": m, "v": v, "gen": g + 1, "best_w": best_w, "best_cost": best_cost, "steps": steps}
        if cfg.average > 0:
            state["recent"] = recent
        atomic_write(state_file, lambda fh, state=state: np.savez(fh, **state))
        log_progress(out, row, log)
    meta = {
        **student_meta(fam, cfg.alpha if not periodic else 0.0, cfg.seed, "evolution"),  # knob: the objective's α
        "evolution": asdict(cfg),
        "validation_cost": best_cost,
        "agent_steps": steps,
        "wall_seconds_last_session": round(time.perf_counter() - t0, 1),
    }
    if eta:  # the mean η as LearnedPolicy's eta head (unit map); a vanishing log_std: sampling is the mean
        meta.update(action_mode="eta", eta_max=float(cfg.eta_max), eta_action="unit")
        arrays = {"log_std": np.array([LOG_STD_ETA])}
        path = export_student(unflatten(best_w, sizes), out / "policy.npz", meta, arrays)
    else:
        path = export_student(_two_logits(unflatten(best_w, sizes)), out / "policy.npz", meta)
    return LearnedPolicy(path)
