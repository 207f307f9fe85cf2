"""Several trained policies as one: the mean of their output layers, written as one wider tanh MLP.

K broadcast-mode policies of the same depth, each ``OBS_DIM → H_k → … → 2``, read the same local observation.
Their *ensemble* decides on the mean of their logits, (1/K)·Σ_k z_k(x): broadcast when the mean of the members'
"broadcast" logit minus "stay silent" logit is positive (one vote weighted by each member's confidence, not a
majority). It is itself an MLP of the same depth, ``OBS_DIM → ΣH_k → … → 2``: the first layer stacks the
members' first layers (every member reads the whole observation), the deeper hidden layers are block-diagonal
(member k's units see only member k's units), and the head is the members' heads side by side, each divided by
K, with the mean of their biases. So the numpy export, :class:`etc_marl.baselines.learned.LearnedPolicy` and
the layout checks need no new format: the ensemble is a plain, wider policy file (D71).

Why: on the ship family the spread between training seeds of the same recipe (0.71–0.79 of the cheapest
baseline's messages as good) is as large as the gap to the target (docs/RESULTS.md); averaging K members
averages part of that seed-to-seed variance away instead of betting on one seed.

    python -m etc_marl.learning.ensemble OUT.npz MEMBER.npz MEMBER.npz …
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from etc_marl.baselines.learned import LearnedPolicy
from etc_marl.learning.dagger import export_student

__all__ = ["combine", "ensemble_layers", "export_ensemble"]

#: sidecar fields the members must share: a policy that reads another layout, normalises otherwise, acts in
#: another mode or was trained on another family is not a member of the same ensemble
SHARED_KEYS = ("format", "activation", "obs_layout", "action_mode", "obs_normalization", "eta_max", "scenario")
#: the fields of members[0]'s sidecar the ensemble's carries (what it reads and was trained on; not its recipe)
MEMBER_KEYS = ("action_mode", "obs_normalization", "lam", "knob", "eta_max", "scenario", "family")


def ensemble_layers(members: Sequence[Sequence[tuple[np.ndarray, np.ndarray]]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ensemble MLP of the members' layers (module docstring): member k's layers ``[(W [out, in], b [out])]``
    → one list of the same depth whose output is the mean of the members' outputs. Raises ValueError when the
    members differ in depth, input width or output width."""
    if len(members) < 1:
        raise ValueError("members: got none, expected at least one policy")
    depth = len(members[0])
    for k, layers in enumerate(members):
        if len(layers) != depth:
            raise ValueError(f"members[{k}]: {len(layers)} layers, expected {depth} (the depth of members[0])")
        for name, got, want in (
            ("inputs", layers[0][0].shape[1], members[0][0][0].shape[1]),
            ("outputs", layers[-1][0].shape[0], members[0][-1][0].shape[0]),
        ):
            if got != want:
                raise ValueError(f"members[{k}]: {got} {name}, expected {want} (those of members[0])")
    K = len(members)
    out = [
        (np.concatenate([m[0][0] for m in members], axis=0), np.concatenate([m[0][1] for m in members]))
    ]  # every member reads the observation: its first layers stacked
    for j in range(1, depth - 1):  # member k's hidden units see only member k's
        rows = sum(m[j][0].shape[0] for m in members)
        cols = sum(m[j][0].shape[1] for m in members)
        W = np.zeros((rows, cols))
        r = c = 0
        for m in members:
            h, w = m[j][0].shape
            W[r : r + h, c : c + w] = m[j][0]
            r, c = r + h, c + w
        out.append((W, np.concatenate([m[j][1] for m in members])))
    if depth == 1:  # no hidden layer: the mean of the linear maps
        return [(sum(m[0][0] for m in members) / K, sum(m[0][1] for m in members) / K)]
    head_W = np.concatenate([m[-1][0] for m in members], axis=1) / K
    head_b = sum(m[-1][1] for m in members) / K
    return [*out, (head_W, head_b)]


def combine(policies: Sequence[LearnedPolicy]) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ensemble layers of loaded policies, after checking that their sidecars agree on
    :data:`SHARED_KEYS` (broadcast mode only: the eta mode's mean of η heads would also need their log σ)."""
    if not policies:
        raise ValueError("policies: got none, expected at least one policy")
    first = policies[0]
    for p in policies:
        if p.action_mode != "broadcast":
            raise ValueError(f"policy {p.path}: field 'action_mode' is {p.action_mode!r}, expected 'broadcast'")
        for key in SHARED_KEYS:
            if p.meta[key] != first.meta[key]:
                raise ValueError(
                    f"policy {p.path}: field {key!r} is {p.meta[key]!r}, expected {first.meta[key]!r} "
                    f"(that of {first.path}): the members of an ensemble must read and act alike"
                )
    return ensemble_layers([p.layers for p in policies])


def export_ensemble(members: Sequence[str | Path], path: str | Path, extra_meta: dict | None = None) -> LearnedPolicy:
    """Write the ensemble of the policy files ``members`` as ``path`` (.npz + .json sidecar) and load it. The
    sidecar is members[0]'s with ``ensemble`` (each member's file, seed, validation cost and agent-steps) and
    the sums of their training costs (``agent_steps``, ``wall_seconds``)."""
    pols = [LearnedPolicy(m) for m in members]
    layers = combine(pols)
    meta = {k: pols[0].meta[k] for k in MEMBER_KEYS if k in pols[0].meta}
    meta["ensemble"] = [
        {
            "file": str(p.path),
            "seed": p.meta.get("seed"),
            "validation_cost": p.meta.get("validation_cost"),
            "agent_steps": p.meta.get("agent_steps"),
            "recipe": p.meta.get("recipe"),
            "command": p.meta.get("command"),
            "init": (p.meta.get("evolution") or {}).get("init"),
        }
        for p in pols
    ]
    steps = [p.meta.get("agent_steps") for p in pols]
    meta["agent_steps"] = int(sum(steps)) if all(isinstance(s, int) for s in steps) else None
    walls = [p.meta.get("wall_seconds", p.meta.get("wall_seconds_last_session")) for p in pols]
    meta["wall_seconds"] = float(sum(walls)) if all(isinstance(w, int | float) for w in walls) else None
    meta["recipe"] = f"ensemble of {len(pols)} policies: the mean of their logits (D71)"
    meta["seed"] = pols[0].meta.get("seed")
    meta.update(extra_meta or {})
    return LearnedPolicy(export_student(layers, path, meta))


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Write the ensemble (mean of the logits) of policy files as one.")
    ap.add_argument("out", help="the ensemble's .npz (its .json sidecar is written beside it)")
    ap.add_argument("members", nargs="+", help="the members' .npz files (each with its .json sidecar)")
    args = ap.parse_args(argv)
    pol = export_ensemble(args.members, args.out)
    print(json.dumps({"out": str(pol.path), "members": len(args.members), "widths": [W.shape for W, _ in pol.layers]}))


if __name__ == "__main__":
    main()
