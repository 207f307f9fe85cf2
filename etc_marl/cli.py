"""The ``etc-marl`` command line.

    etc-marl simulate --scenario PRESET|FILE [--estimator constant|accurate] [--dmax X] [--eta X] [--eta2 X]
                      [--T X] [--policy ctc|always|never|periodic:K] [--seed S] [--json] [--plot FILE.png|DIR]
    etc-marl reproduce [--out DIR] [--seeds N] [--quick] [--only NAME ...] [--fresh]
                       [--backend local|ray] [--address ADDR] [--workers K]
    etc-marl compare [--scenario PRESET|FAMILY|FILE] [--policies analytic,periodic,static,dynamic,relative,random,
                     learned] [--seeds 20 | --draws 50] [--out DIR] [--json] [--policy-file FILE.npz ...]
                     [--no-resume] [--backend local|ray] [--address ADDR] [--workers K]
    etc-marl train --scenario PRESET|FILE [--action-mode broadcast|eta] [--lambda X] [--timesteps N]
                   [--num-envs B] [--seed S] [--out DIR] [--resume | --force] [--p-scale C] [--warm-start FILE]
    etc-marl train --scenario FAMILY [--seed S] [--out DIR]      (the family recipe, as train-family with defaults)
    etc-marl search-schedule --scenario PRESET|FILE --messages M --out FILE.json [--reference-period K]
                   [--horizon T] [--ends T1,T2] [--seeds N]
    etc-marl train-front --scenario PRESET|FILE [--lambdas X,Y,...] [--action-modes broadcast,eta] [--out DIR]
    etc-marl sweep SPEC.toml [--backend local|ray] [--address ADDR] [--workers K] [--out DIR] [--resume | --force]

``etc-marl COMMAND --help`` lists every option with its default. The options of ``train`` and
``train-front`` are derived from :class:`etc_marl.learning.config.TrainConfig` /
:class:`~etc_marl.learning.config.FrontConfig` and :class:`etc_marl.envs.config.EnvConfig` (a field
``num_envs`` is the flag ``--num-envs``, its default the field's, its help the field's docstring), so the
command line and the library have one set of defaults.

``compare`` (the main job) runs every policy over its knob on held-out seeds and prints the table (policy,
knob, R_com, P(q,T), P_tail, ‖ε₀‖, dominated-by; the columns are explained in ``compare --help``); with
``--json`` it prints ONE JSON object ``{"scenario", "seeds", "front_keys", "records": [{"policy", "knob",
"r_com", "P_T", "P_tail", "eps0_T", "messages", "dominated_by", … and each "*_ci95"}]}``. Figures and CSVs go
to ``--out`` (default results/compare-SCENARIO). Without ``--policy-file`` the learned policies are the
shipped ones that fit the scenario (:mod:`etc_marl.baselines.shipped`); which were loaded and why the others
were not is said on stderr. With a scenario family (``--scenario di-formation-family`` or a file with
distributions) every point runs one episode on each of ``--draws`` held-out draws (seeds 5 000 000 …) and is
judged draw by draw against always-broadcast and the cheapest baseline as good
(:mod:`etc_marl.analysis.family_compare`; ``--json`` prints ``{"family", "draws", "draw_seeds",
"draw_scenarios", "baselines", "rtol", "error_keys", "records"}``).

``simulate`` runs one episode and prints a short summary, or with ``--json`` ONE JSON object::

    {"scenario": "di-formation", "seed": 0, "policy": "ctc", "model": "DI", "estimator": "constant",
     "T": 2.0, "dt": 0.01, "dmax": 6.0, "eta": 5.0, "eta2": 7.5, "N": 6, "num_slots": 200, "max_messages": 1200,
     "messages": 34, "r_com": 2.83, "r_com_excl_t0": 2.33, "P_T": 0.0352, "P_tail": 0.0861, "eps0_T": 0.0,
     "diverged": false, "xi": null, "xi_reason": "c3 = 0 because ...", "event_times": [[0.0, 0.38, ...], ...]}

``r_com`` and ``r_com_excl_t0`` are percentages of N̄_m = N·T/Δt (the second without the N broadcasts at
t = 0, docs/DECISIONS.md D8); ``event_times`` lists, per agent, the start times [s] of the slots in which it
broadcast (0.0 is the t = 0 broadcast). ``xi`` is Theorem 1's bound ξ: JSON ``null`` when it is infinite
(the paper's own gains give c₃ = 0, D12), with the reason in ``xi_reason`` (empty when finite). Non-finite
metrics (a diverged episode) are written as ``null`` too, so the output is strict JSON. With ``--plot`` the
object also has ``"plot": PATH``, the file written.

Files: an output directory the user names (``--out DIR``) is created, but not its parents (a mistyped path
must not build a tree elsewhere); ``--plot`` writes into an existing directory.

Errors: bad input (an invalid scenario, option value or file) prints ``etc-marl: error: <message>`` on stderr
— naming the option, the value and what was expected — and exits with 2, as a usage error does; an
interrupted run (Ctrl-C) exits with 130. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import inspect
import json
import math
import re
import sys
import typing
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from etc_marl.util.config_flags import add_config_flags, config_from_args, list_of
from etc_marl.util.paths import path_component

PROG = "etc-marl"


# --------------------------------------------------------------------------------------------------------------
# The parser: usage errors as exceptions (so main() returns 2 in-process), defaults shown in --help
# --------------------------------------------------------------------------------------------------------------
class _UsageError(Exception):
    def __init__(self, parser: argparse.ArgumentParser, message: str):
        super().__init__(message)
        self.parser = parser


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:
        raise _UsageError(self, message)


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Shows each option's default, unless it takes no value, has none (a subcommand of the list: its default
    is None), or its help already says what it is."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.nargs == 0 or action.required or action.default is argparse.SUPPRESS or "default" in text:
            return text
        if action.default is None and not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def _seed(text: str) -> int:
    """An argparse type: a seed, a non-negative integer (numpy's own message for -1 names no option)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"got {text!r}, expected a non-negative integer")
    return value


# How a configuration field looks on the command line when its name, type or metavar is not enough.
# The field keeps its default and its documentation; this only spells the flag.
_FLAG_STYLE: dict[str, dict[str, Any]] = {
    "lam": {"flag": "--lambda", "metavar": "X"},
    "unit_eta": {"flag": "--eta-space", "choices": {"unit": True, "raw": False}},
    "warm_start": {"type": str, "metavar": "SCHEDULE.json"},
    "lams": {"flag": "--lambdas", "type": list_of(float, "comma-separated numbers λ"), "metavar": "LIST"},
    "action_modes": {"type": list_of(str, "comma-separated action modes"), "metavar": "LIST"},
    "num_envs": {"metavar": "B"},
    "seed": {"metavar": "S", "type": _seed},
    "out": {"metavar": "DIR"},
    "horizon": {"metavar": "T"},
    "p_scale": {"metavar": "C"},
}


def _flags_of(parser: argparse.ArgumentParser) -> dict[str, str]:
    """{the library's name of an option (the field or parameter it sets): its flag}."""
    return {a.dest.rsplit("__", 1)[-1]: a.option_strings[-1] for a in parser._actions if a.option_strings}


# --------------------------------------------------------------------------------------------------------------
# The commands' options
# --------------------------------------------------------------------------------------------------------------
_COMPARE_EPILOG = """\
The table, one row per policy point (each policy swept over its knob):
  policy        analytic (Theorem 1's conditions), periodic, static (a fixed threshold), dynamic (Girard's
                dynamic condition (1)), relative (‖e_i‖ ≥ σ‖s̄_i‖ + ε), random, learned
  knob          what is swept: analytic η of condition (1); periodic the period K [slots]; static the
                threshold σ on ‖e_i‖ and ‖ė_i‖; dynamic θ; relative σ; random the per-slot broadcast
                probability (the rate an analytic point reached: what its timing is worth); learned [k], the
                policy file listed below the table (its λ is in the JSON and the CSVs)
  R_com %       messages as a percentage of N·T/Δt (the t = 0 broadcasts included), mean ± 95 % interval
  P(q,T)        the formation energy P at t = T, mean ± 95 % interval over the held-out seeds
  P_tail        the mean of P over the last quarter [0.75 T, T]: low only if the formation holds, not just
                passes through a low P at T
  ‖ε₀(T)‖       (scenarios with a reference) the tracking error at T
  dominated by  the points at least as good on every front key — messages, P(q,T), P_tail (and ‖ε₀(T)‖) —
                and better on one (the first three; "—": the point is on the front)

With a scenario family (a built-in family or a file with distributions), one episode per held-out draw
(seeds 5 000 000 …, --draws of them) and, per point:
  R_com %       mean ± 95 % interval over the draws the point did not diverge on
  P(q,T)/always, P_tail/always
                the geometric mean over the draws of the point's P divided by always-broadcast's on the
                same draw [95 % interval of the log ratio]
  vs cheapest baseline as good
                on each draw the fewest-message baseline (always, periodic, static, relative, random; not
                of the point's own kind) within 2 % of the point's P(q,T) and P_tail or better: the median
                of the point's messages relative to it, the draws on which the point sends no more, and the
                baseline's usual kind
  vs periodic as good
                the same against the periodic schedules, the messages a periodic schedule needs on the
                draw interpolated log-log between the periods run
"""


def _build_parser() -> argparse.ArgumentParser:
    from etc_marl.analysis.compare import DEFAULT_POLICIES, POLICY_NAMES, run_compare
    from etc_marl.analysis.family_compare import DEFAULT_DRAWS
    from etc_marl.analysis.plots import FORMATS
    from etc_marl.baselines.spec import SPEC_FORMS
    from etc_marl.learning.config import PPO_DEFAULTS, FrontConfig, TrainConfig
    from etc_marl.learning.schedule_search import search_schedule
    from etc_marl.reproduce import run_reproduction
    from etc_marl.scenario.families import FAMILIES

    fmt = {"formatter_class": _Formatter}
    parser = _Parser(
        prog=PROG,
        description="Distributed event-triggered formation control (Viel et al., arXiv "
        "1709.06652): simulation, the paper's reproduction, and learning when "
        "to communicate.",
        **fmt,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    scenario_help = "a preset (di-formation, ss-formation, di-tracking, ss-tracking) or a .json/.toml file"

    sim = sub.add_parser(
        "simulate",
        help="run one episode and print its metrics",
        **fmt,
        description="Run one episode of a scenario under a broadcast policy and print its metrics.",
    )
    sim.add_argument("--scenario", required=True, metavar="PRESET|FILE", help=scenario_help)
    sim.add_argument("--estimator", choices=("constant", "accurate"), help="the estimator (default: the scenario's)")
    sim.add_argument("--dmax", type=float, metavar="X", help="perturbation bound D_max (default: the scenario's)")
    sim.add_argument("--eta", type=float, metavar="X", help="η of Theorem 1's condition (1) (default: the scenario's)")
    sim.add_argument(
        "--eta2", type=float, metavar="X", help="η₂ of Theorem 1's condition (2) (default: the scenario's)"
    )
    sim.add_argument(
        "--T", type=float, metavar="X", help="episode length [s], a whole number of slots (default: the scenario's)"
    )
    sim.add_argument("--policy", default="ctc", metavar="POLICY", help=" | ".join(SPEC_FORMS))
    sim.add_argument("--seed", type=_seed, default=0, metavar="S", help="the episode's seed")
    sim.add_argument("--json", action="store_true", help="print one JSON object instead of a summary")
    sim.add_argument(
        "--plot",
        metavar="FILE.png|DIR",
        help="draw the paths, the formation at T and the communication events to this file (its "
        "suffix gives the format), or into this existing directory (default: no figure)",
    )

    rep = sub.add_parser(
        "reproduce",
        help="reproduce the paper's simulation results (CSV + PNG)",
        **fmt,
        description="Run every simulation of the paper's 'Simulation results' section over seeds, "
        "writing CSV and PNG files as it goes (resumable).",
    )
    rep_out = inspect.signature(run_reproduction).parameters["out"].default
    rep.add_argument("--out", metavar="DIR", help=f"output directory (default: {rep_out})")
    rep.add_argument("--seeds", type=int, default=10, metavar="N", help="episodes (seeds 0 … N-1) per point")
    rep.add_argument("--quick", action="store_true", help="2 seeds and a coarse grid (a smoke test)")
    rep.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        help="run only these experiments: di_formation_grid ss_formation di_tracking_grid "
        "ss_tracking_example ss_tracking_grid eta_extension dmax_extension sensitivity "
        "(default: all)",
    )
    rep.add_argument(
        "--fresh", action="store_true", help="delete the experiments' CSVs and batch files first (no resuming)"
    )
    _backend_arguments(rep, "grid points")

    compare_defaults = inspect.signature(run_compare).parameters
    cmp_ = sub.add_parser(
        "compare",
        help="compare triggering policies (the main job)",
        epilog=_COMPARE_EPILOG,
        **fmt,
        description="Every policy over its knob on held-out seeds: table, JSON, figures, CSVs.",
    )
    cmp_.add_argument(
        "--scenario",
        default="di-formation",
        metavar="PRESET|FAMILY|FILE",
        help=scenario_help + f", or a scenario family ({', '.join(FAMILIES)}, or a file with distributions)",
    )
    cmp_.add_argument(
        "--policies",
        default=",".join(DEFAULT_POLICIES),
        metavar="LIST",
        help=f"comma-separated, from {', '.join(POLICY_NAMES)}; over a family also 'teacher' (the privileged "
        "lookahead teacher, not a local policy: opt-in, it costs (N + 1)·40 times an episode)",
    )
    cmp_.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="N",
        help=f"held-out episodes per point of a scenario (seeds 1 000 000 …; default: "
        f"{compare_defaults['num_seeds'].default})",
    )
    cmp_.add_argument(
        "--draws",
        type=int,
        default=None,
        metavar="N",
        help=f"held-out draws of a family, one episode each (seeds 5 000 000 …; default: {DEFAULT_DRAWS}; "
        "with a plain scenario: its family of one)",
    )
    cmp_.add_argument("--out", metavar="DIR", help="output directory (default: results/compare-SCENARIO)")
    cmp_.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    cmp_.add_argument(
        "--policy-file",
        nargs="+",
        default=[],
        metavar="FILE.npz",
        help="learned policies to compare (default: the shipped ones that fit the scenario)",
    )
    cmp_.add_argument(
        "--no-resume",
        dest="resume",
        action="store_false",
        help="start afresh instead of reading back the points already in OUT/batches/",
    )
    _backend_arguments(cmp_, "policy points")
    cmp_.add_argument(
        "--format",
        dest="fmt",
        choices=FORMATS,
        default=compare_defaults["fmt"].default,
        help="file format of the figures",
    )
    cmp_.add_argument(
        "--dpi", type=float, default=compare_defaults["dpi"].default, metavar="X", help="resolution of the figures"
    )

    def training_parser(name: str, help: str, description: str, config, skip: tuple[str, ...]):
        # train and train-front: --scenario, the config's fields as flags, and PPO's learning rate
        p = sub.add_parser(name, help=help, **fmt, description=description)
        p.add_argument("--scenario", required=True, metavar="PRESET|FILE", help=scenario_help)
        add_config_flags(p, config, style=_FLAG_STYLE, skip=skip)
        lr = PPO_DEFAULTS["learning_rate"]
        p.add_argument("--learning-rate", type=float, default=lr, metavar="X", help="PPO's learning rate")
        return p

    training_parser(
        "train",
        "train a PPO triggering policy (needs the rl extra)",
        "stable-baselines3 PPO on SharedPolicyVecEnv; resumable; exports numpy weights. "
        "The options are the fields of etc_marl.learning.config.TrainConfig and "
        "etc_marl.envs.config.EnvConfig. With a scenario family (--scenario di-formation-family, or a file "
        "with distributions) it runs the family recipe instead, as train-family with its defaults: only "
        "--seed and --out apply.",
        TrainConfig(),
        ("ppo_kwargs", "progress", "command"),
    )

    from etc_marl.learning.family_recipe import FamilyTrainConfig

    tf = sub.add_parser(
        "train-family",
        help="train one local triggering policy for a scenario family (DAgger from the privileged teacher, "
        "then an evolution strategy; needs the rl extra)",
        **fmt,
        description="The family recipe of etc_marl.learning.family_recipe: the lookahead teacher distilled "
        "into a local MLP, fine-tuned against the periodic schedule as good on each training draw. "
        "Resumable; exports numpy weights to OUT/policy.npz. The options are the fields of FamilyTrainConfig.",
    )
    tf.add_argument("--scenario", required=True, metavar="FAMILY|FILE", help="a scenario family (name or file)")
    add_config_flags(tf, FamilyTrainConfig(), style=_FLAG_STYLE)

    ss_defaults = inspect.signature(search_schedule).parameters
    ss = sub.add_parser(
        "search-schedule",
        help="search an open-loop broadcast schedule (a teacher for --warm-start)",
        **fmt,
        description="Coordinate descent on per-agent broadcast slots against a periodic "
        "schedule; writes FILE as it improves and resumes from it.",
    )
    ss.add_argument("--scenario", required=True, metavar="PRESET|FILE", help=scenario_help)
    ss.add_argument("--messages", type=int, required=True, metavar="M", help="broadcasts per agent after t = 0")
    ss.add_argument("--out", required=True, metavar="FILE.json", help="the schedule file written (and resumed)")
    ss.add_argument(
        "--reference-period",
        type=list_of(int, "a period K or one per end, K1,K2"),
        default=str(ss_defaults["reference_period"].default),
        metavar="K[,K2]",
        help="periodic(K) to beat, or one period per end",
    )
    ss.add_argument("--horizon", type=float, metavar="T", help="episode length searched (default: the scenario's T)")
    ss.add_argument(
        "--ends",
        type=list_of(float, "comma-separated times [s]"),
        metavar="T1,T2",
        help="times at which P and its tail are scored (default: the horizon)",
    )
    seeds = list(ss_defaults["seeds"].default)
    ss.add_argument(
        "--seeds", type=int, default=len(seeds), metavar="N", help=f"training seeds {seeds[0]} … {seeds[0]}+N-1"
    )
    ss.add_argument(
        "--init",
        metavar="FILE.json",
        help="start from this schedule file's schedule (default: broadcasts spread uniformly)",
    )
    ss.add_argument(
        "--max-evaluations",
        type=int,
        metavar="N",
        help="stop after N evaluations (default: none; the search is deterministic: the same N, the same schedule)",
    )

    tfront = training_parser(
        "train-front",
        "train one policy per λ (resumable)",
        "One PPO policy per λ and action mode into OUT/MODE_lamλ, skipping the finished "
        "ones. The options are the fields of etc_marl.learning.config.FrontConfig and "
        "of its TrainConfig.",
        FrontConfig(),
        (
            "train.out",
            "train.resume",
            "train.force",
            "train.warm_start",
            "train.bc_epochs",
            "train.critic_warmup",
            "train.ppo_kwargs",
            "train.progress",
            "train.command",
            "train.env.action_mode",
            "train.env.lam",
        ),
    )
    tfront.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: one run after the other here; ray: one Ray Tune trial per (mode, λ, seed) (the ray extra)",
    )
    tfront.add_argument(
        "--seeds",
        type=list_of(int, "comma-separated seeds"),
        metavar="LIST",
        help="with --backend ray: training seeds, one run each (OUT/MODE_lamλ_seedS; default: --seed alone)",
    )
    tfront.add_argument("--address", metavar="ADDR", help="with --backend ray: a running cluster (default: start one)")
    tfront.add_argument("--workers", type=int, metavar="K", help="with --backend ray: trials at most at once")

    sw = sub.add_parser(
        "sweep",
        help="run a sweep (scenarios × fields × policy knobs × seeds) locally or on Ray; resumable",
        **fmt,
        description="The product a TOML spec describes (docs/SWEEPS.md, examples/sweeps/), run in batches: one "
        "Parquet file per batch as it finishes, the merged OUT/table.parquet and OUT/summary.csv at the end. "
        "Needs pyarrow; --backend ray needs the ray extra.",
    )
    sw.add_argument("spec", metavar="SPEC.toml", help="the sweep's specification")
    sw.add_argument("--backend", choices=("local", "ray"), default="local", help="where the batches run")
    sw.add_argument(
        "--address",
        metavar="ADDR",
        help="a running Ray cluster (auto, HOST:6379, ray://HOST:10001; default: start a local one for the run)",
    )
    sw.add_argument("--workers", type=int, metavar="K", help="Ray tasks at most at once (default: the cluster's CPUs)")
    sw.add_argument("--out", metavar="DIR", help="output directory (default: results/sweep-NAME)")
    again = sw.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="finish the sweep in OUT, rerunning only missing batches")
    again.add_argument("--force", action="store_true", help="delete the sweep in OUT and start afresh")
    return parser


# --------------------------------------------------------------------------------------------------------------
# Inputs checked at the boundary: the scenario (resolved once), output paths
# --------------------------------------------------------------------------------------------------------------
def _scenario(spec: str, resolve=None):
    """The Scenario of ``--scenario`` (or what ``resolve`` makes of it); a bad name or file is reported as the
    flag's error."""
    from etc_marl.scenario import ScenarioError, resolve_scenario

    try:
        return (resolve or resolve_scenario)(spec)
    except ScenarioError as err:
        if err.field == "scenario":
            raise ValueError(f"--scenario: got {err.value!r}, expected {err.expected}") from None
        raise


def _check_out(flag: str, path: str | None, *, file: bool = False) -> None:
    """An output path the user named: a directory must not be a file (or a file a directory), and its parent
    must exist — unless it is a directory whose path is relative and stays inside the working directory
    (``results/run1``): then the missing folders are created as the path names them. So a typo never creates
    folders elsewhere, e.g. at the filesystem root."""
    if path is None:
        return
    p = Path(path)
    if file and p.is_dir():
        raise ValueError(f"{flag}: got {path!r}, which is a directory, expected a file name")
    if not file and p.exists() and not p.is_dir():
        raise ValueError(f"{flag}: got {path!r}, which is a file, expected a directory")
    parent = p.parent
    inside_cwd = not file and not p.is_absolute() and ".." not in p.parts
    if not parent.is_dir() and not inside_cwd:
        raise ValueError(
            f"{flag}: got {path!r}, but the directory {str(parent)!r} does not exist (an absolute "
            "or ..-path's folders are not created: make the directory first)"
        )


def _plot_path(flag: str, path: str, default_name: str) -> Path:
    """Where ``--plot`` writes: the file named (its suffix a format matplotlib writes), or ``default_name``
    inside a directory that exists."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    p = Path(path)
    if p.is_dir():
        return p / default_name
    formats = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if p.suffix[1:].lower() not in formats:
        raise ValueError(
            f"{flag}: got {path!r}, expected a file name ending in a figure format "
            f"({', '.join('.' + f for f in sorted(formats))}) or an existing directory"
        )
    _check_out(flag, path, file=True)
    return p


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    return value


# --------------------------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------------------------
_SIMULATE_OVERRIDES = {
    "estimator": "estimator",
    "T": "T",
    "dmax": "perturbation.dmax",
    "eta": "trigger.eta",
    "eta2": "trigger.eta2",
}


def simulate(args: argparse.Namespace) -> int:
    from etc_marl.analysis.rollout import rollout
    from etc_marl.baselines.spec import policy_from_spec
    from etc_marl.scenario import ScenarioError

    sc = _scenario(args.scenario)
    changes = {key: getattr(args, name) for name, key in _SIMULATE_OVERRIDES.items() if getattr(args, name) is not None}
    if changes:
        try:
            sc = sc.replace(**changes)
        except ScenarioError as err:
            flag = next((f"--{n}" for n, key in _SIMULATE_OVERRIDES.items() if key == err.field), None)
            if flag is None:
                raise
            raise ValueError(f"{flag}: {err}") from None
    policy = policy_from_spec(args.policy)  # a clear error before any work
    plot = None
    if args.plot is not None:
        name = f"{path_component(sc.name)}-{path_component(args.policy)}-seed{args.seed}.png"
        plot = _plot_path("--plot", args.plot, name)
    roll = rollout(sc, policy, seed=args.seed, keep_positions=plot is not None)
    m = roll.metrics(0)
    out: dict[str, Any] = {
        "scenario": sc.name,
        "seed": args.seed,
        "policy": args.policy,
        "model": sc.model,
        "estimator": sc.estimator,
        "T": sc.T,
        "dt": sc.dt,
        "dmax": sc.perturbation.dmax,
        "eta": sc.trigger.eta,
        "eta2": sc.trigger.eta2,
        "N": sc.N,
        "num_slots": sc.num_slots,
        "max_messages": sc.N * sc.num_slots,
    }
    md = m.to_dict()
    event_times = md.pop("event_times")
    out.update(md)
    out["xi"] = None if math.isinf(roll.xi) else float(roll.xi)
    out["xi_reason"] = roll.xi_reason
    out["event_times"] = event_times
    if plot is not None:
        from etc_marl.analysis.plots import plot_episode

        plot_episode(roll, plot)
        out["plot"] = str(plot)
    if args.json:
        print(json.dumps(_finite_or_none(out), allow_nan=False))
        return 0
    xi = "inf" if out["xi"] is None else f"{out['xi']:.4g}"
    lines = [
        f"{sc.name}: {sc.model} model, {sc.estimator} estimator, T = {sc.T:g} s, Dmax = {sc.perturbation.dmax:g}, "
        f"η = {sc.trigger.eta:g}, η₂ = {sc.trigger.eta2:g}, policy {args.policy}, seed {args.seed}",
        f"  messages N_m = {m.messages} of {out['max_messages']}: R_com = {m.r_com:.2f} % "
        f"({m.r_com_excl_t0:.2f} % without the {sc.N} at t = 0)",
        f"  P(q,T) = {m.P_T:.4g}   mean P over the last quarter = {m.P_tail:.4g}"
        + (f"   ‖ε₀(T)‖ = {m.eps0_T:.4g}" if sc.reference is not None else ""),
        f"  ξ = {xi}" + (f" ({roll.xi_reason})" if roll.xi_reason else ""),
        f"  broadcasts per agent: {', '.join(str(len(ev)) for ev in event_times)}",
    ]
    if m.diverged:
        lines.append("  DIVERGED: the episode was stopped when |state| exceeded the simulator's bound")
    if plot is not None:
        lines.append(f"  figure: {plot}")
    print("\n".join(lines))
    return 0


def _backend_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """--backend, --address, --workers: where the batches (of compare, reproduce) run (docs/SWEEPS.md)."""
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help=f"where the {what} run, one batch each: this process, or Ray tasks (the ray extra)",
    )
    p.add_argument(
        "--address",
        metavar="ADDR",
        help="with --backend ray: a running Ray cluster (auto, HOST:6379, ray://HOST:10001; default: start a "
        "local one for the run)",
    )
    p.add_argument("--workers", type=int, metavar="K", help="with --backend ray: Ray tasks at most at once")


@contextlib.contextmanager
def _runner(args: argparse.Namespace):
    """The backend of ``--backend/--address/--workers`` (None: this process); on Ray one session for the run."""
    from etc_marl.sweep.run import backend_runner

    for flag in ("address", "workers"):
        if getattr(args, flag) is not None and args.backend != "ray":
            raise ValueError(f"--{flag}: got {getattr(args, flag)!r}, but the backend is local: add --backend ray")
    runner = backend_runner(args.backend, args.address, args.workers)
    if args.backend != "ray":
        yield None
        return
    from etc_marl.sweep.ray_backend import ray_session

    with ray_session(args.address, args.workers):
        yield runner


def reproduce(args: argparse.Namespace) -> int:
    from etc_marl.reproduce import run_reproduction

    _check_out("--out", args.out)
    out = args.out or inspect.signature(run_reproduction).parameters["out"].default
    with _runner(args) as runner:
        res = run_reproduction(out, args.seeds, quick=args.quick, only=args.only, fresh=args.fresh, runner=runner)
    print(
        f"{out}: {sum(r['points_run'] for r in res['results'].values())} points run in "
        f"{res['info']['total_wall_s']:.1f} s; comparison in {out}/paper_comparison.md"
    )
    return 0


def _names(paths: list[Path]) -> str:
    return ", ".join(p.stem for p in paths)


def _shipped_report(fit: list[Path], skipped: list[tuple[Path, str]]) -> list[str]:
    """Which shipped policies were loaded and, grouped by reason, why the others were not."""
    lines = [f"learned: loaded the shipped {_names(fit)} (trained on this scenario)"] if fit else []
    by_reason: dict[str, list[Path]] = {}
    for path, why in skipped:
        by_reason.setdefault(why, []).append(path)
    for why, paths in by_reason.items():
        head, sep, fields = why.partition(" differs in ")
        if sep:  # a long list of fields: the first few tell why
            names = fields.split(", ")
            why = head + sep + ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
        lines.append(f"learned: skipped {_names(paths)}: {why}")
    return lines


def _family_or_scenario(spec: str):
    """The Family or Scenario of ``compare --scenario``; a bad name or file is reported as the flag's error."""
    from etc_marl.analysis.family_compare import family_or_scenario

    return _scenario(spec, family_or_scenario)


def compare(args: argparse.Namespace) -> int:
    from etc_marl.analysis.compare import POLICY_NAMES, records_json, run_compare, table
    from etc_marl.baselines.learned import LearnedPolicy
    from etc_marl.scenario.family import Family

    sc = _family_or_scenario(args.scenario)
    names = [x.strip() for x in args.policies.split(",") if x.strip()]
    if not names:  # run_compare reads an empty list as "all of them"
        raise ValueError(f"--policies: got {args.policies!r}, expected comma-separated names from {POLICY_NAMES}")
    if args.policy_file and "learned" not in names:
        raise ValueError(f"--policy-file: given, but --policies {args.policies!r} has no 'learned': add it")
    _check_out("--out", args.out)
    if isinstance(sc, Family) or args.draws is not None:
        return _compare_family(args, sc, names)
    seeds = inspect.signature(run_compare).parameters["num_seeds"].default if args.seeds is None else args.seeds
    learned, report = [], []
    if "learned" in names:
        from etc_marl.baselines.shipped import select_shipped

        files = args.policy_file
        if not files:
            files, skipped = select_shipped(sc)
            report = _shipped_report(files, skipped)
        for f in files:
            try:
                learned.append(LearnedPolicy(f))
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
                text = str(err) if str(f) in str(err) else f"{f}: {err}"
                raise ValueError(f"--policy-file: {text}") from None
        if not learned:
            report.append(
                f"no learned policy fits scenario {sc.name!r}; train one with\n"
                f"  etc-marl train --scenario {args.scenario} --action-mode eta --lambda 0.01\n"
                "and pass it with --policy-file RUN/policy.npz"
            )
    out = args.out or f"results/compare-{path_component(sc.name)}"
    with _runner(args) as runner:
        summaries, dom = run_compare(
            sc, names, seeds, out, learned=learned, resume=args.resume, fmt=args.fmt, dpi=args.dpi, runner=runner
        )
    for line in report:  # after the run, so that a bad argument's error is all an invalid command prints
        print(f"{PROG}: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(_finite_or_none(records_json(summaries, dom, sc, seeds))))
    else:
        print(table(summaries, dom, sc))
        print(
            f"\nfigures and CSVs in {out}/ "
            f"(front.{args.fmt}, P_t.{args.fmt}, raster.{args.fmt}, summary.csv, records.csv)"
        )
    return 0


def _compare_family(args: argparse.Namespace, spec, names: list[str]) -> int:
    """``compare`` over a family's draws (a plain scenario with ``--draws``: its family of one)."""
    from etc_marl.analysis.family_compare import (
        DEFAULT_DRAWS,
        GROUP_POINTS,
        as_family,
        draw_seeds,
        run_family_compare,
        table,
    )
    from etc_marl.baselines.learned import LearnedPolicy

    fam = as_family(spec)
    if args.seeds is not None:
        raise ValueError(
            f"--seeds: got {args.seeds}, but {fam.name!r} is a family, whose episodes are its draws: use --draws"
        )
    num_draws = DEFAULT_DRAWS if args.draws is None else args.draws
    draw_seeds(num_draws)  # a bad --draws is answered before any work
    learned = []
    files = args.policy_file
    shipped = False
    if "learned" in names and not files:
        from etc_marl.baselines.shipped import select_shipped_family

        files, shipped = select_shipped_family(fam.to_dict()), True
    for f in files if "learned" in names else []:
        try:
            learned.append(LearnedPolicy(f))
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
            text = str(err) if str(f) in str(err) else f"{f}: {err}"
            raise ValueError(f"--policy-file: {text}") from None
    out = args.out or f"results/compare-{path_component(fam.name)}"
    with _runner(args) as runner:
        res = run_family_compare(
            fam,
            names,
            num_draws,
            out,
            learned=learned,
            resume=args.resume,
            fmt=args.fmt,
            dpi=args.dpi,
            runner=runner,
            group=GROUP_POINTS,  # the points in one simulator per system (D65): files as each group finishes
        )
    if "learned" in names and shipped:
        print(
            f"{PROG}: learned: loaded the shipped {_names(files)} (trained on this family)"
            if learned
            else f"{PROG}: learned: no shipped policy was trained on {fam.name!r} (as given: a family file that "
            "changes a distribution is another family); train one with etc-marl train-family --scenario "
            f"{args.scenario} and pass it with --policy-file RUN/policy.npz",
            file=sys.stderr,
        )
    if args.json:
        from etc_marl.analysis.family_compare import records_json

        print(json.dumps(_finite_or_none(records_json(res))))
    else:
        print(table(res))
        print(
            f"\nfigures and CSVs in {out}/ (family_front.{args.fmt}, family_savings.{args.fmt}, draws.csv, "
            "summary.csv, records.csv)"
        )
    return 0


def _train_config(args: argparse.Namespace, config: Any) -> Any:
    """The configuration the flags give, with the learning rate into PPO's keyword arguments."""
    from etc_marl.learning.config import PPO_DEFAULTS

    cfg = config_from_args(config, args, style=_FLAG_STYLE)
    train_cfg = cfg.train if hasattr(cfg, "train") else cfg
    changes: dict[str, Any] = {"command": " ".join([PROG, *args.argv])}
    if args.learning_rate != PPO_DEFAULTS["learning_rate"]:
        changes["ppo_kwargs"] = {**(train_cfg.ppo_kwargs or {}), "learning_rate": args.learning_rate}
    train_cfg = dataclasses.replace(train_cfg, **changes)
    return dataclasses.replace(cfg, train=train_cfg) if hasattr(cfg, "train") else train_cfg


def train_cmd(args: argparse.Namespace) -> int:
    from etc_marl.learning.config import TrainConfig
    from etc_marl.learning.training import train
    from etc_marl.scenario.family import Family

    sc = _family_or_scenario(args.scenario)
    if isinstance(sc, Family):
        # Over a family, PPO from a random start does not reach the baselines (docs/RESULTS.md): train runs the
        # recipe that does, the family recipe (D43), with its defaults; PPO's options do not apply there.
        return _train_family(args, sc)
    _check_out("--out", args.out)
    path = train(sc, _train_config(args, TrainConfig()))
    steps = json.loads(path.with_suffix(".json").read_text())["timesteps"]
    print(f"policy written to {path} (sidecar {path.with_suffix('.json')}) after {steps:,} agent-steps")
    return 0


_TRAIN_FLAGS_OVER_A_FAMILY = ("--scenario", "--seed", "--out")


def _train_family(args: argparse.Namespace, fam) -> int:
    """``etc-marl train --scenario FAMILY``: the family recipe with its defaults, ``--seed`` and ``--out``."""
    from etc_marl.learning.family_recipe import FamilyTrainConfig, train_family

    given = [a.split("=", 1)[0] for a in args.argv[1:] if a.startswith("--")]
    ppo_only = [a for a in given if a not in _TRAIN_FLAGS_OVER_A_FAMILY]
    if ppo_only:
        raise ValueError(
            f"{', '.join(ppo_only)}: PPO's options, but {fam.name!r} is a scenario family, which etc-marl train "
            f"trains with the family recipe (it takes {', '.join(_TRAIN_FLAGS_OVER_A_FAMILY)}); for the "
            f"recipe's own options use etc-marl train-family --scenario {args.scenario}"
        )
    _check_out("--out", args.out)
    print(f"{PROG}: {fam.name!r} is a scenario family: training with the family recipe (etc-marl train-family)")
    return _report_family_policy(train_family(fam, FamilyTrainConfig(seed=args.seed, out=args.out)))


def train_family_cmd(args: argparse.Namespace) -> int:
    from etc_marl.learning.family_recipe import FamilyTrainConfig, train_family
    from etc_marl.scenario.family import Family

    fam = _family_or_scenario(args.scenario)
    if not isinstance(fam, Family):
        raise ValueError(
            f"--scenario: got {args.scenario!r}, a single scenario; train-family takes a family "
            "(train a policy for one scenario with etc-marl train)"
        )
    _check_out("--out", args.out)
    cfg = config_from_args(FamilyTrainConfig(), args, style=_FLAG_STYLE)
    return _report_family_policy(train_family(fam, cfg))


def _report_family_policy(pol) -> int:
    meta = pol.meta
    print(
        f"policy written to {pol.path} (sidecar {pol.path.with_suffix('.json')}) after "
        f"{meta['agent_steps']:,} agent-steps of the evolution stage"
    )
    return 0


def search_schedule_cmd(args: argparse.Namespace) -> int:
    from etc_marl.baselines.schedule import OpenLoopSchedule
    from etc_marl.learning.schedule_search import search_schedule

    sc = _scenario(args.scenario)
    _check_out("--out", args.out, file=True)
    init = None if args.init is None else OpenLoopSchedule.load(args.init).slots
    periods = args.reference_period
    rec = search_schedule(
        sc,
        args.messages,
        args.out,
        reference_period=periods[0] if len(periods) == 1 else periods,
        ends=args.ends,
        horizon=args.horizon,
        seeds=range(500, 500 + args.seeds),
        progress=True,
        init=init,
        max_evaluations=args.max_evaluations,
    )
    print(
        f"schedule written to {args.out}: worst ratio to periodic({','.join(map(str, periods))}) "
        f"{rec['score']:.4f} ({rec['evaluations']} evaluations)"
    )
    return 0


def train_front_cmd(args: argparse.Namespace) -> int:
    from etc_marl.learning.config import FrontConfig
    from etc_marl.learning.training import train_front

    sc = _scenario(args.scenario)
    _check_out("--out", args.out)
    if args.backend == "ray":
        from etc_marl.sweep.tune_front import train_front_ray

        cfg = _train_config(args, FrontConfig())
        paths = train_front_ray(sc, cfg, seeds=args.seeds, address=args.address, workers=args.workers)
        print("\n".join(str(p) for p in paths))
        return 0
    for flag in ("seeds", "address", "workers"):
        if getattr(args, flag) is not None:
            raise ValueError(f"--{flag}: given, but the backend is local: add --backend ray (locally: --seed)")
    paths = train_front(sc, _train_config(args, FrontConfig()))
    print("\n".join(str(p) for p in paths))
    return 0


def sweep_cmd(args: argparse.Namespace) -> int:
    from etc_marl.sweep.run import run_sweep, summary_text

    _check_out("--out", args.out)
    res = run_sweep(
        args.spec,
        args.out,
        backend=args.backend,
        address=args.address,
        workers=args.workers,
        resume=args.resume,
        force=args.force,
    )
    grid = [c for c in res.table.column_names if c.startswith("grid.")]
    print(summary_text(res.summary, grid))
    print(
        f"\n{res.table.num_rows} episodes in {res.ran + res.reused} batches ({res.ran} run, {res.reused} read back): "
        f"{res.out}/table.parquet, summary.csv, batches/"
    )
    return 0


COMMANDS = {
    "simulate": simulate,
    "reproduce": reproduce,
    "compare": compare,
    "train": train_cmd,
    "train-front": train_front_cmd,
    "train-family": train_family_cmd,
    "search-schedule": search_schedule_cmd,
    "sweep": sweep_cmd,
}

# Names the library uses for what a flag sets, where they are not the flag's own name.
_ALIASES = {
    "num_episodes": "num_envs",
    "experiment": "only",
    "num_seeds": "seeds",
    "period": "reference_period",
    "policy_file": "policy_file",
}


def _message(err: BaseException, args: argparse.Namespace, parser: argparse.ArgumentParser) -> str:
    """The error's message in the command line's words: the library's option names replaced by the flags,
    and a file the message is about named with the flag that gave it."""
    from etc_marl.scenario import ScenarioError

    flags = _flags_of(parser)
    given: dict[str, str] = {}  # a file named on the command line: its flag
    for a in parser._actions:
        value = getattr(args, a.dest, None) if a.option_strings else None
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and ("/" in v or Path(v).exists()):
                given[v] = a.option_strings[-1]
    if isinstance(err, OSError) and err.filename is not None:
        flag = given.get(str(err.filename))
        return f"{flag + ': ' if flag else ''}{err.filename}: {err.strerror or err}"
    text = str(err)
    if isinstance(err, ScenarioError) and getattr(args, "scenario", None) in given:  # a field of the file: name it
        return f"--scenario {args.scenario}: {text}"
    if isinstance(err, json.JSONDecodeError):
        return f"a file read is not valid JSON ({text})"
    names = {**{k: k for k in flags}, **{a: b for a, b in _ALIASES.items() if b in flags}}

    def flag_of(name: str) -> str:
        return flags[names[name]]

    head = re.match(r"(\w+)(?=: )", text)
    if head and head.group(1) in names:  # "lam: got -1.0, expected …"
        text = flag_of(head.group(1)) + text[head.end() :]
    # elsewhere only identifiers no sentence holds by accident (action_mode = 'eta', num_episodes …)
    text = re.sub(
        r"(?<![\w.-])([A-Za-z]+_[A-Za-z_]+|lam)\b(?!\.)",
        lambda m: flag_of(m.group(1)) if m.group(1) in names else m.group(1),
        text,
    )
    if not text.startswith("--"):
        flag = next((f for v, f in given.items() if v in text), None)
        if flag is not None:  # "schedule file X: not valid JSON" → "--init: schedule file X: …"
            text = f"{flag}: {text}"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = _build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except _UsageError as err:
        sys.stderr.write(err.parser.format_usage())
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help: argparse has printed it
        return exc.code if isinstance(exc.code, int) else 0
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    args.argv = argv
    from etc_marl.learning.training import MissingExtraError

    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[args.command]
    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print(f"\n{PROG}: interrupted", file=sys.stderr)
        return 130
    # bad input: ScenarioError and every other validation error are ValueErrors (a bad JSON file too), a
    # missing or unwritable file an OSError, a policy's weights that are no zip file a BadZipFile
    except (ValueError, OSError, zipfile.BadZipFile, MissingExtraError) as err:
        print(f"{PROG}: error: {_message(err, args, sub)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
