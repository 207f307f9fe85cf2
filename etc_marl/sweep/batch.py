"""One batch of a sweep: what a worker runs, and the table it returns.

The task, its runner and the table's columns are :mod:`etc_marl.analysis.batches`' (``etc-marl compare`` and
``reproduce`` run on them too, D55); a sweep's batches run the job
:func:`etc_marl.analysis.family_compare.draws_columns`: the draws through
:func:`~etc_marl.analysis.family_compare.run_draws`, the comparison's one per-draw driver (the draws of one
system in one simulator).

The table (:data:`COLUMNS`): ``scenario`` (as the spec names it), ``name`` (the scenario's or family's name),
one ``grid.FIELD`` column per grid field, ``policy`` (the kind), ``knob``, ``label`` (the policy as the spec
gives it), ``draw`` (k: the k-th seed of the sweep), ``seed``, the draw's mission (``N``, ``T``,
``num_slots``, ``dmax``, ``eta``) and the episode's record (``messages``, ``r_com``, ``r_com_excl_t0``,
``P_T``, ``P_tail``, ``eps0_T``, ``diverged``; :class:`~etc_marl.analysis.metrics.EpisodeRecord`).
"""

from __future__ import annotations

from etc_marl.analysis.batches import COLUMNS, GRID_TYPES, RECORD_COLUMNS, BatchTask, arrow_table, run_batch
from etc_marl.analysis.family_compare import draws_columns

__all__ = ["COLUMNS", "RECORD_COLUMNS", "BatchTask", "draws_columns", "run_batch", "table_types", "to_arrow"]


def table_types(grid_types: dict[str, str]) -> dict[str, str]:
    """The sweep table's columns in order and their Arrow types (``grid_types``: {``grid.FIELD``: "float" …})."""
    types = {k: GRID_TYPES[t] for k, t in grid_types.items()}
    return {"scenario": "string", "name": "string", **types, **{k: v for k, v in COLUMNS.items() if k not in types}}


def to_arrow(cols: dict[str, list], grid_types: dict[str, str]):
    """The columns as a pyarrow Table with fixed types, so every batch's file has the same schema whatever its
    values."""
    return arrow_table(cols, table_types(grid_types))
