"""Trained triggering policies shipped with the package (NAME.npz + NAME.json, see
:mod:`etc_marl.baselines.learned`), picked by compatibility with the scenario compared on.

A policy fits a scenario when the scenario in its sidecar equals that scenario in every field except
:data:`IGNORED`: the model, N, n, Δt and the substeps, the formation and graph (offsets, K), the gains, the
trigger's η and η₂ (the observation carries condition (1)'s and (2)'s sides), the estimator, the
perturbation, the reference, the initial state and the mismatch all shape what the policy observes. A file
that keeps a preset's name but changes any of those does not get the preset's policies; a copy of a preset
under another name does.
"""

from __future__ import annotations

import json
from pathlib import Path

from etc_marl.scenario import Scenario, resolve_scenario

HERE = Path(__file__).parent
#: Scenario fields a shipped policy may differ in: the name; the horizon T (the local observation has no
#: clock, and the cloned policies were trained on 3 s so that the end of the horizon does not shape them,
#: docs/RESULTS.md); and allow_outside_theorem (a switch of validation, not of the dynamics).
IGNORED = ("name", "T", "allow_outside_theorem")


def _differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """The (dotted) fields in which two scenario dicts differ, one level into sub-tables."""
    out = []
    for key in sorted(set(a) | set(b)):
        if not prefix and key in IGNORED:
            continue
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict) and not prefix:
            out += _differences(x, y, f"{key}.")
        elif x != y:
            out.append(prefix + key)
    return out


def incompatibility(meta: dict, scenario: Scenario) -> str | None:
    """Why the policy with sidecar ``meta`` does not fit ``scenario`` (None when it does)."""
    try:
        trained = Scenario.from_dict(meta["scenario"])  # filled in with today's defaults (e.g. new fields)
    except (KeyError, TypeError, ValueError) as err:
        return f"its sidecar's scenario cannot be read ({err})"
    diff = _differences(trained.to_dict(), scenario.to_dict())
    if diff:
        return f"trained on a scenario that differs in {', '.join(diff)}"
    return None


def select_shipped(scenario: Scenario | str | Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The shipped policies that fit ``scenario`` (.npz paths), and the others with the reason each was left out."""
    sc = resolve_scenario(scenario)
    fit, skipped = [], []
    for side in sorted(HERE.glob("*.json")):
        npz = side.with_suffix(".npz")
        try:
            meta = json.loads(side.read_text())
        except json.JSONDecodeError as err:
            skipped.append((npz, f"its sidecar is not valid JSON ({err})"))
            continue
        if "family" in meta:  # trained on a family, not a scenario: select_shipped_family picks it
            skipped.append((npz, "a family policy (compare it over its family: --scenario FAMILY)"))
            continue
        why = "no weights file beside the sidecar" if not npz.exists() else incompatibility(meta, sc)
        if why is None:
            fit.append(npz)
        else:
            skipped.append((npz, why))
    return fit, skipped


def shipped_policies(scenario: Scenario | str | Path) -> list[Path]:
    """The shipped policies that fit ``scenario`` (a Scenario, preset name or file), by file name."""
    return select_shipped(scenario)[0]


def select_shipped_family(family_dict: dict, probe: int = 8) -> list[Path]:
    """The shipped family policies trained on the family ``family_dict`` (a Family's ``to_dict()``): those whose
    sidecar's ``family``, read with today's defaults, draws the same missions for the draw seeds 0 … probe − 1
    (a family file that changes any distribution does not get them; a field added since keeps its default)."""
    from etc_marl.scenario.family import Family

    def missions(fam_dict: dict) -> list[dict]:
        return [
            {k: v for k, v in sc.to_dict().items() if k != "name"}
            for sc in Family.from_dict(fam_dict).draws(range(probe))
        ]

    want = missions(family_dict)
    fit = []
    for side in sorted(HERE.glob("*.json")):
        npz = side.with_suffix(".npz")
        try:
            meta = json.loads(side.read_text())
            if "family" not in meta or not npz.exists():
                continue
            got = missions(meta["family"])
        except (json.JSONDecodeError, ValueError, TypeError, KeyError):
            continue
        if got == want:
            fit.append(npz)
    return fit
