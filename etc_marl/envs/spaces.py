"""The observation bound every env form declares, and the clip that keeps observations inside it.

``obs_normalization="symlog"``: every entry is sign(x)·log(1 + |x|) of a float64 x, and for every finite
float64 x that is at most log1p(1.8e308) = 709.78, so ±1000 holds every observation whose raw value is
finite. Raw values are finite while the simulator's state is far from float64's overflow: an episode whose
state leaves its divergence bound (``etc_marl.core.simulator.DEFAULT_BOUND`` = 1e6 by default) is put back
to its last state inside it and ended. The largest entries, the sides of Theorem 1's condition (1), grow
like |state|⁷ (measured on the four presets with every state entry at ±s: 8e20–1e25 at s = 1e3, 8e41–2e46
at s = 1e6, symlog 97–107), so at the default bound the symlog observation stays below 107; a raw value
could overflow float64 only beyond |state| ≈ 1e43. The bound is kept at 1000 rather than tightened so that
checkpoints saved against this space keep loading (SB3 compares spaces on ``PPO.load``).

``obs_normalization="none"``: the raw values in float32, whose largest finite value is the bound. Within
the default divergence bound the sides already exceed it (2e46 > 3.4e38 above), so a raw entry would
become ±inf in float32; it is clipped to ±float32 max instead.

The same clip (:func:`clip_observations`) is applied in :meth:`etc_marl.envs.core.FormationBatch.observations`,
so every form's observations lie in its declared space.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = ["OBS_BOUNDS", "SYMLOG_BOUND", "RAW_BOUND", "clip_observations", "obs_bound", "observation_box"]

#: |symlog(x)| <= log1p(float64 max) < 709.8 for every finite x (module docstring).
SYMLOG_BOUND = 1000.0
#: The largest finite float32.
RAW_BOUND = float(np.finfo(np.float32).max)
OBS_BOUNDS: dict[str, float] = {"symlog": SYMLOG_BOUND, "none": RAW_BOUND}


def obs_bound(normalization: str) -> float:
    """The bound B of the observation space Box(−B, B) under ``normalization`` ("symlog" or "none")."""
    return OBS_BOUNDS[normalization]


def observation_box(normalization: str, shape: tuple[int, ...]) -> spaces.Box:
    """Box(−B, B, shape, float32) with B = :func:`obs_bound`."""
    bound = obs_bound(normalization)
    return spaces.Box(-bound, bound, shape, np.float32)


#: (−B, B) in float32 per normalisation, for the clip
_CLIP_BOUNDS = {k: (np.float32(-v), np.float32(v)) for k, v in OBS_BOUNDS.items()}


try:  # the clip ufunc that np.clip calls (numpy >= 2 moved it to numpy._core), without np.clip's Python layers
    from numpy._core.umath import clip as _clip
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.umath import clip as _clip


def clip_observations(obs: np.ndarray, normalization: str) -> np.ndarray:
    """Observations clipped into the declared bound, in place (float32 [..., OBS_DIM])."""
    lo, hi = _CLIP_BOUNDS[normalization]
    # np.clip's result (NaN stays NaN) in one pass of its ufunc: np.clip's Python layers cost 3× the call on a small
    # batch, where an episode driver clips every slot, and maximum then minimum (two passes) 5× it on B·N = 6 144
    # agents (docs/PERFORMANCE.md, 2026-12-22)
    return _clip(obs, lo, hi, out=obs)
