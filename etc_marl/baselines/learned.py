"""A trained triggering policy as plain numpy: an SB3 PPO actor exported by :mod:`etc_marl.learning.training`.

A policy is two files side by side: ``NAME.npz`` (the actor's layers ``W0, b0, W1, b1, …`` — the last pair
is the action head — and, for the eta mode, ``log_std``) and ``NAME.json`` (the sidecar: scenario,
observation layout and normalisation, action mode, λ, η_max, training seed, command, git revision, time).
It runs without torch, batched: observations ``[B, N, OBS_DIM]`` in, actions ``[B, N]`` out.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from etc_marl.baselines.base import BasePolicy
from etc_marl.core.action_maps import eta_from_action
from etc_marl.core.observation import layout
from etc_marl.scenario import Scenario

ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}
SIDECAR_KEYS = (
    "format",
    "action_mode",
    "obs_normalization",
    "obs_layout",
    "activation",
    "lam",
    "eta_max",
    "scenario",
    "seed",
)
FORMAT = "etc_marl-policy-v1"


class LearnedPolicy(BasePolicy):
    """A numpy MLP actor loaded from ``path`` (.npz, with its .json sidecar next to it).

    Args:
        path: the .npz file (or its stem).
        deterministic: argmax of the logits (broadcast mode) / the mean η (eta mode); otherwise sampled.
        seed: seed of the sampling stream (reset() reseeds it from the evaluation's seed when None).
    """

    name = "learned"

    def __init__(self, path: str | Path, deterministic: bool = True, seed: int | None = None):
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        side = path.with_suffix(".json")
        for p in (path, side):
            if not p.exists():
                raise FileNotFoundError(f"policy file {p} not found (a learned policy is NAME.npz + NAME.json)")
        try:
            meta = json.loads(side.read_text())
        except json.JSONDecodeError as err:
            raise ValueError(f"policy sidecar {side}: not valid JSON ({err})") from None
        missing = [k for k in SIDECAR_KEYS if k not in meta]
        if missing:
            raise ValueError(f"policy sidecar {side}: missing field(s) {missing}, expected {list(SIDECAR_KEYS)}")
        if meta["format"] != FORMAT:
            raise ValueError(f"policy sidecar {side}: field 'format' is {meta['format']!r}, expected {FORMAT!r}")
        # layout 1, layout 2 = layout 1 + the channel's acknowledgements (D40), or layout 3 = layout 1 + agent i's
        # history (D64)
        if meta["obs_layout"] not in (layout(), layout(ack=True), layout(history=True)):
            raise ValueError(
                f"policy sidecar {side}: field 'obs_layout' is {meta['obs_layout']}, which does not "
                f"match this version's observation layout {layout()} (or {layout(ack=True)} with channel "
                f"acknowledgements, or {layout(history=True)} with the history fields): retrain or export again"
            )
        self.ack = meta["obs_layout"] == layout(ack=True)
        #: reads layout 3 (D64): a driver builds its observation with the history fields (Observer(history=True))
        self.history = meta["obs_layout"] == layout(history=True)
        self.obs_dim = int(meta["obs_layout"]["dim"])
        if meta["action_mode"] not in ("broadcast", "eta"):
            raise ValueError(
                f"policy sidecar {side}: field 'action_mode' is {meta['action_mode']!r}, expected 'broadcast' or 'eta'"
            )
        if meta["activation"] not in ACTIVATIONS:
            raise ValueError(
                f"policy sidecar {side}: field 'activation' is {meta['activation']!r}, expected one "
                f"of {sorted(ACTIVATIONS)}"
            )
        super().__init__(meta["obs_normalization"])
        self.meta = meta
        self.path = path
        self.action_mode = meta["action_mode"]
        self.eta_max = float(meta["eta_max"])
        self.lam = float(meta["lam"])
        self.tag = path.stem
        with np.load(path) as z:
            k = 0
            self.layers: list[tuple[np.ndarray, np.ndarray]] = []
            while f"W{k}" in z:
                self.layers.append((z[f"W{k}"].astype(np.float64), z[f"b{k}"].astype(np.float64)))
                k += 1
            self.log_std = z["log_std"].astype(np.float64) if "log_std" in z else None
        if not self.layers or self.layers[0][0].shape[1] != self.obs_dim:
            got = self.layers[0][0].shape[1] if self.layers else 0
            raise ValueError(
                f"policy weights {path}: first layer takes {got} inputs, expected the observation's {self.obs_dim}"
            )
        self._act = ACTIVATIONS[meta["activation"]]
        self.deterministic = deterministic
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    @property
    def knob(self) -> float | None:
        """λ, the reward weight it was trained with; None for a family student (its sidecar's ``knob``: null),
        which was trained against the baselines themselves and has no such weight (D43)."""
        return self.meta.get("knob", self.lam)

    def reset(self, num_episodes: int, scenario: Scenario, seed: int | None = None) -> None:
        if self.ack and not scenario.channel.ack:
            raise ValueError(
                f"policy {self.path}: its field 'obs_layout' is {layout(ack=True)}, which does not match the "
                f"observation layout {layout()} of scenario {scenario.name!r} (no channel acknowledgements: "
                "channel.ack = false): run it on a channel with ack = true, or retrain"
            )
        if self.history and scenario.channel.ack:
            raise ValueError(
                f"policy {self.path}: its field 'obs_layout' is {layout(history=True)} (layout 3, the history "
                f"fields), which does not match scenario {scenario.name!r}'s channel with acknowledgements "
                "(layout 2): run it on a channel with ack = false, or retrain"
            )
        super().reset(num_episodes, scenario, seed)
        if self._seed is None:
            self._rng = np.random.default_rng(None if seed is None else [seed, 0x1EA2])

    def head(self, obs: np.ndarray) -> np.ndarray:
        """The action head's output: logits [..., 2] (broadcast) or the mean η [..., 1] (eta). A layout-1
        policy reads the layout-1 prefix of a layout-2 or layout-3 observation (D40, D64); a layout-3 policy
        needs the history fields (a driver's ``Observer(sim, history=True)``)."""
        if obs.shape[-1] < self.obs_dim:
            want = "layout 3, with the history fields (D64)" if self.history else "layout 2, with acknowledgements"
            raise ValueError(
                f"policy {self.path}: observations of width {obs.shape[-1]}, expected {self.obs_dim} ({want}): "
                f"build them with local_observations(sim, history={self.history}) / Observer(sim, history=...)"
            )
        x = obs[..., : self.obs_dim].astype(np.float64)
        for W, b in self.layers[:-1]:
            x = self._act(x @ W.T + b)
        W, b = self.layers[-1]
        return x @ W.T + b

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        out = self.head(obs)
        if self.action_mode == "broadcast":
            if self.deterministic:
                return out[..., 1] > out[..., 0]
            p1 = 1.0 / (1.0 + np.exp(out[..., 0] - out[..., 1]))
            return self._rng.random(p1.shape) < p1
        mean = out[..., 0]
        if not self.deterministic:
            mean = mean + np.exp(self.log_std[0]) * self._rng.standard_normal(mean.shape)
        # trained on [-1, 1] mapped onto [0, eta_max] ("unit"), or on [0, eta_max] itself
        return eta_from_action(mean, self.eta_max, unit=self.meta.get("eta_action") == "unit")
