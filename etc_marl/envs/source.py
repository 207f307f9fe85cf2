"""What an environment runs on: one scenario, or a family of scenarios drawn anew at every reset.

:func:`resolve_family` turns the ``scenario`` argument of every env form into a
:class:`~etc_marl.scenario.family.Family`: a Family passes through, a built-in family name
(:data:`etc_marl.scenario.families.FAMILIES`) or a JSON/TOML family file gives that family, and anything
:func:`~etc_marl.scenario.resolve_scenario` takes (a preset name, a Scenario, a dict, a scenario file) gives
a family of one, which every form runs exactly as it ran that scenario before families existed.

The other helpers read what a family fixes for the whole life of an env, whatever it draws: the largest
threshold η (the eta action's bound, so the action space does not move between draws), the team sizes N
with their probabilities, and the family conditioned on one team size (the sub-batches of
:class:`etc_marl.envs.sb3.SharedPolicyVecEnv`).
"""

from __future__ import annotations

import copy
import json
import os
import tomllib
from pathlib import Path
from typing import Any

from etc_marl.core.simulator import SHARED_FIELDS, SHARED_PERTURBATION
from etc_marl.scenario import PRESETS, Scenario, ScenarioError, resolve_scenario
from etc_marl.scenario.families import FAMILIES, family
from etc_marl.scenario.family import DISTRIBUTIONS, Family
from etc_marl.scenario.io import MAX_FILE_BYTES

__all__ = [
    "EXPECTED",
    "conditioned_on_team_size",
    "drawn_shared_field",
    "eta_upper",
    "require_one_team_size",
    "resolve_family",
    "team_size_field",
    "team_weights",
]

#: What the ``scenario`` argument of an env form may be.
EXPECTED = (
    f"a preset name {sorted(PRESETS)}, a family name {sorted(FAMILIES)}, a .json/.toml scenario or family file, "
    "a dict, a Scenario or a Family"
)
#: Keys only a family has (generators of what a scenario lists).
_FAMILY_KEYS = ("formation", "graph")
#: Scenario fields that are matrices: a list there is a value, never a distribution.
_MATRICES = ("initial_positions", "initial_velocities", "offsets", "K")


def resolve_family(spec: Any) -> Family:
    """The Family of an env's ``scenario`` argument (module docstring); a plain scenario is a family of one.

    Bad input raises :class:`~etc_marl.ScenarioError`: for something that reads as a family (a generator
    key, a generated start, a distribution), the family's own error; otherwise the scenario's, as before
    families existed (an unknown name lists the family names too).
    """
    if isinstance(spec, Family):
        return spec
    if isinstance(spec, str) and spec in FAMILIES:
        return family(spec)
    if isinstance(spec, Scenario):
        return Family(spec)
    if isinstance(spec, dict):
        return Family(spec) if _reads_as_family(spec) else Family(resolve_scenario(spec))
    path = _family_file(spec)
    if path is not None:
        return Family.load(path)
    try:
        return Family(resolve_scenario(spec))
    except ScenarioError as err:
        if err.field == "scenario" and isinstance(spec, str) and not Path(spec).suffix:
            raise ScenarioError("scenario", spec, EXPECTED) from None
        raise


def _family_file(spec: Any) -> Path | None:
    """``spec`` as the path of an existing .json/.toml file whose content reads as a family, else None (the
    scenario reader then answers, with its checks of size, encoding and syntax)."""
    if not isinstance(spec, str | os.PathLike):
        return None
    try:
        path = Path(spec)
        if path.suffix not in (".json", ".toml") or not path.is_file() or path.stat().st_size > MAX_FILE_BYTES:
            return None
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (OSError, ValueError, RecursionError):  # unreadable, not UTF-8, not JSON/TOML: the scenario error
        return None
    return path if isinstance(data, dict) and _reads_as_family(data) else None


def _reads_as_family(data: dict) -> bool:
    """Whether a table of fields is meant as a family: a generator key, a generated start or a distribution."""
    if any(k in data for k in _FAMILY_KEYS) or isinstance(data.get("initial_positions"), dict):
        return True
    return _has_distribution({k: v for k, v in data.items() if k not in _MATRICES})


def _has_distribution(tree: Any) -> bool:
    return _first_distribution(tree, "") is not None


def _first_distribution(tree: Any, path: str) -> tuple[str, Any] | None:
    """(path, value) of the first distribution in a table of fields, or None."""
    if _is_distribution(tree):
        return path, tree
    if isinstance(tree, dict):
        for k, v in tree.items():
            found = _first_distribution(v, f"{path}.{k}" if path else k)
            if found is not None:
                return found
    return None


# ---------------------------------------------------------------------------------------------------
# What a family fixes
# ---------------------------------------------------------------------------------------------------
def _upper(value: Any) -> float:
    """The largest value a (numeric) field of a family can draw (a choice's options may be distributions)."""
    if _is_distribution(value):
        ((kind, arg),) = value.items()
        return max(_upper(v) for v in arg) if kind == "choice" else float(arg[1])
    return float(value)


def _is_distribution(value: Any) -> bool:
    return isinstance(value, dict) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def eta_upper(fam: Family) -> float:
    """The largest threshold η of Theorem 1's condition (1) that a draw of ``fam`` can have."""
    if not fam.random:
        return float(fam.draw(0).trigger.eta)
    trigger = fam.spec.get("trigger", {})
    if "eta" not in trigger:
        return float(fam.draw(0).trigger.eta)  # the schema's default, the same in every draw
    return _upper(trigger["eta"])


def team_size_field(fam: Family) -> str:
    """The family field that draws the team size N (for error messages)."""
    form = fam.spec.get("formation")
    if form is None:
        return "initial_positions"
    ((shape, _),) = form.items()
    return f"formation.{shape}.N"


def team_weights(fam: Family) -> dict[int, float]:
    """P(N = k) for every team size k a draw of ``fam`` can have, ascending in k (they add up to 1)."""
    form = fam.spec.get("formation")
    if form is None:
        return {fam.team_sizes()[0]: 1.0}
    ((_, params),) = form.items()
    value = params.get("N", 6)
    if isinstance(value, list | tuple):
        value = {"randint": list(value)}
    if isinstance(value, dict) and next(iter(value)) == "choice":
        listed = [int(v) for v in value["choice"]]
        return {k: listed.count(k) / len(listed) for k in sorted(set(listed))}
    sizes = fam.team_sizes()
    return {k: 1.0 / len(sizes) for k in sizes}


def conditioned_on_team_size(fam: Family, N: int) -> Family:
    """``fam`` with the team size fixed at N: its draws are ``fam``'s draws given N.

    Every field of a family is drawn from its own stream (:mod:`etc_marl.scenario.family`), so draw s of the
    conditioned family equals draw s of ``fam`` whenever that draw has N agents.
    """
    if N not in fam.team_sizes():
        raise ScenarioError(team_size_field(fam), N, f"one of the family's team sizes {fam.team_sizes()}")
    if len(fam.team_sizes()) == 1:
        return fam
    spec = copy.deepcopy(fam.spec)
    ((shape, params),) = spec["formation"].items()
    params["N"] = int(N)
    return Family(spec, name=fam.name)


def drawn_shared_field(fam: Family) -> tuple[str, Any] | None:
    """(path, distribution) of the first field ``fam`` draws that the episodes of one BatchSimulator batch must
    share (``SHARED_FIELDS`` of :mod:`etc_marl.core.simulator`, the reference's mode and the perturbation's
    frame, D32, D36), or None.

    The team size N is not looked at here (:func:`team_size_field`); T, starts, offsets, K, the true θ, D_max,
    the mismatch level, the perturbation's process, parameters and levels, and a manoeuvre's kind and
    parameters may differ between the episodes of a batch (D36). A drawn reference is shared unless every
    option is a manoeuvre (the reference's mode is the batch's).
    """
    spec = fam.spec
    for key in SHARED_FIELDS:
        if key in ("N", "model") or key not in spec:
            continue
        found = _first_distribution(spec[key], key)
        if found is not None:
            return found
    ref = spec.get("reference")
    found = _first_distribution(ref, "reference")
    if found is not None and not _only_manoeuvres(ref):
        return found
    pert = {k: v for k, v in spec.get("perturbation", {}).items() if k in SHARED_PERTURBATION}
    return _first_distribution(pert, "perturbation")


def _only_manoeuvres(ref: Any) -> bool:
    """Whether every reference a family's ``reference`` entry can draw is a manoeuvre (kind lissajous or legs,
    written out: a drawn kind counts as not)."""
    if _is_distribution(ref):
        ((kind, arg),) = ref.items()
        return kind == "choice" and all(_only_manoeuvres(option) for option in arg)
    return isinstance(ref, dict) and ref.get("kind", "paper") in ("lissajous", "legs")


def require_one_team_size(fam: Family, form: str, why: str) -> None:
    """ScenarioError naming the team-size field when a draw of ``fam`` can change N, which ``form`` cannot
    follow (``why``)."""
    sizes = fam.team_sizes()
    if len(sizes) > 1:
        raise ScenarioError(
            team_size_field(fam),
            sizes,
            f"one team size for {form} ({why}); fix N, or use formation_v0 (PettingZoo) "
            "or SharedPolicyVecEnv, which take a family whose N varies",
        )
