"""Sweeps: the product of scenarios or family fields, policy knobs and seeds, run in batches on this machine or
on a Ray cluster, one Parquet file per batch, resumable (``etc-marl sweep``, docs/SWEEPS.md).

:mod:`~etc_marl.sweep.spec` reads and expands the TOML spec, :mod:`~etc_marl.sweep.batch` runs one batch (the
comparison's per-draw driver), :mod:`~etc_marl.sweep.run` the files and the local backend,
:mod:`~etc_marl.sweep.ray_backend` the Ray backend; :func:`backend_runner` gives the backend that ``etc-marl
compare`` and ``reproduce`` run their batches on (``--backend local|ray``, D55).
"""

from etc_marl.sweep.run import BACKENDS, SweepResult, backend_runner, run_sweep
from etc_marl.sweep.spec import SweepSpec, load_spec

__all__ = ["BACKENDS", "SweepResult", "SweepSpec", "backend_runner", "load_spec", "run_sweep"]
