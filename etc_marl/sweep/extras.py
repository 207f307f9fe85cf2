"""The optional packages a sweep needs, imported on use with an error that says how to install them."""

from __future__ import annotations

from etc_marl.learning.training import MissingExtraError

__all__ = ["MissingSweepExtraError", "import_pyarrow", "import_ray"]


class MissingSweepExtraError(MissingExtraError):
    """A sweep was asked for without pyarrow (a dependency) or, for the Ray backend, ray (the extra) installed."""


def import_pyarrow():
    """pyarrow and its Parquet module."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:
        raise MissingSweepExtraError(
            "etc-marl sweep writes Parquet and needs pyarrow: pip install pyarrow (one of etc_marl's dependencies, "
            "missing from this environment)"
        ) from err
    return pa, pq


def import_ray():
    """ray."""
    try:
        import ray
    except ImportError as err:
        raise MissingSweepExtraError(
            "the ray backend needs the ray extra: pip install 'etc_marl[ray]' (or run with backend 'local')"
        ) from err
    return ray
