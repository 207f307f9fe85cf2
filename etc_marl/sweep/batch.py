"""One batch of a sweep: what a worker runs, and the table it returns.

A :class:`BatchTask` holds everything its rows depend on — the draws' scenarios, their seeds, the policy
object, the columns that name the variant and the policy — so that :func:`run_batch` is a pure function of
it: the local backend calls it in this process, the Ray backend in a worker (it is pickled there), and both
get the same rows. The episodes run through :func:`etc_marl.analysis.family_compare.run_draws`, the
comparison's one per-draw driver (the draws of one system in one simulator).

The table (:data:`COLUMNS`): ``scenario`` (as the spec names it), ``name`` (the scenario's or family's name),
one ``grid.FIELD`` column per grid field, ``policy`` (the kind), ``knob``, ``label`` (the policy as the spec
gives it), ``draw`` (k: the k-th seed of the sweep), ``seed``, the draw's mission (``N``, ``T``,
``num_slots``, ``dmax``, ``eta``) and the episode's record (``messages``, ``r_com``, ``r_com_excl_t0``,
``P_T``, ``P_tail``, ``eps0_T``, ``diverged``; :class:`~etc_marl.analysis.metrics.EpisodeRecord`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from etc_marl.analysis.family_compare import run_draws
from etc_marl.baselines.base import Policy
from etc_marl.scenario import Scenario

__all__ = ["COLUMNS", "RECORD_COLUMNS", "BatchTask", "run_batch", "to_arrow"]

#: the record's columns and their Arrow types (the grid's columns sit between ``name`` and ``policy``)
RECORD_COLUMNS = {
    "messages": "int64",
    "r_com": "float64",
    "r_com_excl_t0": "float64",
    "P_T": "float64",
    "P_tail": "float64",
    "eps0_T": "float64",
    "diverged": "bool",
}
COLUMNS = {
    "scenario": "string",
    "name": "string",
    "policy": "string",
    "knob": "float64",
    "label": "string",
    "draw": "int64",
    "seed": "int64",
    "N": "int64",
    "T": "float64",
    "num_slots": "int64",
    "dmax": "float64",
    "eta": "float64",
    **RECORD_COLUMNS,
}
GRID_TYPES = {"float": "float64", "bool": "bool", "str": "string", "json": "string"}


@dataclass
class BatchTask:
    """A batch ready to run: draw ``first_draw + d`` is ``scenarios[d]`` on ``seeds[d]`` under ``policy``;
    ``grid`` the variant's grid columns {``grid.FIELD``: (value, type)}."""

    key: str
    scenario: str
    name: str
    grid: dict[str, tuple[Any, str]]
    label: str
    policy: Policy
    first_draw: int
    scenarios: list[Scenario]
    seeds: list[int]


def _grid_value(value: Any, kind: str) -> Any:
    if kind == "json":
        return json.dumps(value, sort_keys=True)
    return float(value) if kind == "float" else value


def run_batch(task: BatchTask) -> dict[str, list]:
    """The batch's rows as columns {name: [value per draw]} (module docstring for the columns)."""
    pol = task.policy
    records = run_draws(pol, task.scenarios, task.seeds)
    n = len(records)
    knob = pol.knob
    cols: dict[str, list] = {
        "scenario": [task.scenario] * n,
        "name": [task.name] * n,
        **{k: [_grid_value(v, t)] * n for k, (v, t) in task.grid.items()},
        "policy": [pol.name] * n,
        "knob": [None if knob is None else float(knob)] * n,  # null: a policy without a knob
        "label": [task.label] * n,
        "draw": [task.first_draw + d for d in range(n)],
        "seed": [int(s) for s in task.seeds],
        "N": [sc.N for sc in task.scenarios],
        "T": [float(sc.T) for sc in task.scenarios],
        "num_slots": [sc.num_slots for sc in task.scenarios],
        "dmax": [float(sc.perturbation.dmax) for sc in task.scenarios],
        "eta": [float(sc.trigger.eta) for sc in task.scenarios],
    }
    for k in RECORD_COLUMNS:
        cols[k] = [getattr(r, k) for r in records]
    return cols


def to_arrow(cols: dict[str, list], grid_types: dict[str, str]):
    """The columns as a pyarrow Table with fixed types (``grid_types``: {``grid.FIELD``: "float" …}), so every
    batch's file has the same schema whatever its values."""
    import pyarrow as pa

    arrow = {"string": pa.string(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
    types = {**{k: GRID_TYPES[t] for k, t in grid_types.items()}, **COLUMNS}
    order = ["scenario", "name", *grid_types, *(k for k in COLUMNS if k not in ("scenario", "name"))]
    return pa.table({k: pa.array(cols[k], type=arrow[types[k]]) for k in order})
