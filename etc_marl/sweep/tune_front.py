"""``etc-marl train-front --backend ray``: one Ray Tune trial per (action mode, λ, seed), resumable.

Each trial is :func:`etc_marl.learning.training.train` with the trial's action mode, λ and seed set explicitly
in its :class:`~etc_marl.learning.config.TrainConfig` (Tune does not make a run reproducible by itself; the
training's seed seeds the network, PPO's sampling and the episodes, D51), into ``OUT/MODE_lamλ`` (one seed,
the layout of the local front, so either backend finishes the other's front) or ``OUT/MODE_lamλ_seedS``
(several). Resuming is the local front's: a run whose policy is exported is skipped before any trial
starts, an unfinished one continues from its own checkpoint (``train(..., resume=True)``), so a front killed
at any point and started again redoes only the unfinished runs, on either backend. Trials run with one
torch thread and etc_marl's serial kernel (D50).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from etc_marl.envs.core import ACTION_MODES
from etc_marl.learning.config import FrontConfig
from etc_marl.scenario import Scenario, resolve_scenario
from etc_marl.sweep.extras import import_ray
from etc_marl.sweep.ray_backend import WORKER_ENV
from etc_marl.util.paths import path_component

__all__ = ["front_runs", "train_front_ray"]


def front_runs(cfg: FrontConfig, seeds: list[int], out: Path) -> list[dict]:
    """The front's runs, in the local front's order (mode, then λ) and then seed: {mode, lam, seed, out}."""
    runs = []
    for mode in cfg.action_modes:
        for lam in cfg.lams:
            for s in seeds:
                name = f"{mode}_lam{lam:g}" + (f"_seed{s}" if len(seeds) > 1 else "")
                runs.append({"mode": mode, "lam": float(lam), "seed": int(s), "out": str(out / name)})
    return runs


def _finished(run: dict) -> bool:
    d = Path(run["out"])
    return (d / "policy.npz").exists() and (d / "policy.json").exists()


def _trial(config: dict) -> None:
    """One Tune trial: one training run (module docstring)."""
    from ray import tune

    import etc_marl
    from etc_marl.learning.training import train

    etc_marl.set_num_threads(1)
    run = config["run"]
    path = train(
        config["scenario"],
        config["train"],
        action_mode=run["mode"],
        lam=run["lam"],
        seed=run["seed"],
        out=run["out"],
        resume=True,
        force=False,
        progress=False,
    )
    tune.report({"done": 1, "policy": str(path)})


def train_front_ray(
    scenario: Scenario | str | Path,
    config: FrontConfig | None = None,
    *,
    seeds: list[int] | None = None,
    address: str | None = None,
    workers: int | None = None,
) -> list[Path]:
    """The front of :func:`~etc_marl.learning.training.train_front` as Tune trials; returns the policies' paths in
    :func:`front_runs` order. ``seeds``: training seeds (default: the config's one); ``address``/``workers`` as
    in :func:`etc_marl.sweep.ray_backend.run_ray`. The output folder must be reachable from every worker
    (a local cluster, or a shared file system): the runs write their checkpoints there."""
    cfg = config or FrontConfig()
    for name in ("lams", "action_modes"):
        if not getattr(cfg, name):
            raise ValueError(f"{name}: got {getattr(cfg, name)!r}, expected at least one")
    bad = [m for m in cfg.action_modes if m not in ACTION_MODES]
    if bad:
        raise ValueError(f"action_modes: got {bad[0]!r}, expected modes from {ACTION_MODES}")
    seeds = [cfg.train.seed] if seeds is None else list(seeds)
    if not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
        raise ValueError(f"seeds: got {seeds!r}, expected non-negative integers, at least one")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds: got {seeds!r}, expected each seed once")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: got {workers!r}, expected an integer >= 1")
    sc = resolve_scenario(scenario)
    out = Path(cfg.out) if cfg.out is not None else Path("runs") / f"front-{path_component(sc.name)}"
    out = out.resolve()  # the trials run in other folders
    runs = front_runs(cfg, seeds, out)
    todo = [r for r in runs if not _finished(r)]
    if todo:
        ray = import_ray()
        os.environ.setdefault("TUNE_DISABLE_AUTO_CALLBACK_LOGGERS", "1")  # no TensorBoard/CSV/JSON files per trial
        from ray import tune

        started = not ray.is_initialized()
        if started:
            kwargs = {"include_dashboard": False, "logging_level": "ERROR", "runtime_env": {"env_vars": WORKER_ENV}}
            ray.init(address=address, **({"num_cpus": workers} if address is None else {}), **kwargs)
        try:
            train_cfg = dataclasses.replace(cfg.train, progress=False)
            trainable = tune.with_resources(_trial, {"cpu": 1})
            tuner = tune.Tuner(
                trainable,
                param_space={"scenario": sc, "train": train_cfg, "run": tune.grid_search(todo)},
                tune_config=tune.TuneConfig(max_concurrent_trials=workers, reuse_actors=False),
                run_config=tune.RunConfig(
                    name=f"front-{path_component(sc.name)}",
                    storage_path=str(out / "tune"),
                    verbose=0,
                ),
            )
            results = tuner.fit()
            errors = [r.error for r in results if r.error is not None]
            if errors:
                raise RuntimeError(f"train-front: {len(errors)} of {len(todo)} Tune trials failed: {errors[0]}")
        finally:
            if started:
                ray.shutdown()
    missing = [r["out"] for r in runs if not _finished(r)]
    if missing:
        raise RuntimeError(f"train-front: runs without an exported policy after the trials: {missing}")
    return [Path(r["out"]) / "policy.npz" for r in runs]
