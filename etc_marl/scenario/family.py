"""Scenario families: seeded distributions over scenarios, for training and judging policies on missions
they have never seen.

A family is written like a scenario (the same fields, in a JSON/TOML file or a dict), except that any field
may be given as a distribution instead of a value, and two family-only fields generate what a scenario lists:

=====================================================  ===========================================================
``T = { choice = [2, 4, 6] }``                          one of the listed values
``perturbation.dmax = { uniform = [2, 10] }``           uniform on [lo, hi]
``trigger.eta = { loguniform = [0.5, 50] }``            log-uniform on [lo, hi] (lo > 0)
``substeps = { randint = [4, 8] }``                     an integer in [lo, hi], both included
``formation = { polygon = { N = [4, 10], side = 2 } }`` offsets p_i and the team size N (``N`` an integer, an
                                                        inclusive range [lo, hi], or a distribution); shapes
                                                        ``polygon`` (side), ``line`` (spacing), ``grid`` (spacing,
                                                        columns), ``random`` (box, min_distance)
``graph = { kind = "ring+chords", max_degree = 4,``     the spring matrix K: kinds ``ring``, ``ring+chords``
``          weight = 0.185, chords = 2 }``              (max_degree, chords = "opposite" or a count),
                                                        ``k-nearest`` (k), ``complete``, ``random`` (p); always
                                                        connected; ``weight`` (and ``chord_weight``) set k_ij
``initial_positions = { box = [[-6, 6], [-6, 6]] }``    starts uniform in a box (one [lo, hi] per coordinate)
``initial_positions = { around = { spread = 1 } }``     the formation, each agent displaced by up to ``spread``
``channel.p_loss = { uniform = [0, 0.3] }``            a channel's parameters like any other field (D37)
``reference = { choice = [{ kind = "legs",``            one of the options; an option may itself be a
``    speed = { uniform = [2, 5] } }, ...] }``          distribution or a table holding some (drawn in turn)
``theta_scale = { each = { uniform = [0.9, 1.1] } }``   one value per agent, each drawn from the distribution
                                                        on its own stream (agent i's: path ``theta_scale[i]``);
                                                        also ``perturbation.levels = { each = ... }`` (D35)
=====================================================  ===========================================================

Generator parameters may themselves be distributions (``side = { uniform = [1.5, 3] }``). See
:mod:`etc_marl.scenario.generators` for what each generator does.

:meth:`Family.draw` is a pure function of (family, seed): the same seed gives the same scenario on every
machine, and each field is drawn from its own stream (seeded by the seed and the field's path), so adding a
distributed field to a family does not change the draws of the others. A drawn scenario is an ordinary
:class:`~etc_marl.scenario.schema.Scenario`: ``family.draw(7).save("bug.toml")`` writes it out for a bug
report. A plain scenario is a family of one: every seed draws the scenario itself, unchanged.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from etc_marl.scenario.generators import (
    FORMATIONS,
    GRAPHS,
    formation_offsets,
    graph_matrix,
    starts_around,
    starts_in_box,
)
from etc_marl.scenario.schema import MODEL_DIMS, Scenario, ScenarioError

__all__ = ["DISTRIBUTIONS", "Family"]

#: The distributions a field may be given as.
DISTRIBUTIONS = ("choice", "loguniform", "randint", "uniform")
_FAMILY_KEYS = ("formation", "graph")
#: The per-agent fields that may be given as ``{ each = <distribution> }``: N values, one per agent (D35).
PER_AGENT = ("theta_scale", "perturbation.levels")
_MATRICES = ("initial_positions", "initial_velocities", "offsets", "K")


class Family:
    """A seeded distribution over scenarios (module docstring for the syntax).

    ``spec``: the family's fields as a dict (a file's content), or a :class:`Scenario` (a family of one).
    """

    def __init__(self, spec: dict | Scenario, name: str | None = None):
        if isinstance(spec, Scenario):
            self._plain: Scenario | None = spec
            spec = spec.to_dict()
        else:
            if not isinstance(spec, dict):
                raise ScenarioError("<root>", spec, "a table/object of scenario or family fields")
            self._plain = None
        self.spec: dict = copy.deepcopy(spec)
        self.name: str = name if name is not None else str(self.spec.get("name", "custom"))
        self._check()
        if self._plain is None and not self.random:
            self._plain = Scenario.from_dict(self.spec)

    # -- construction ----------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict) -> Family:
        return cls(data)

    @classmethod
    def load(cls, path: str | Path) -> Family:
        """A family (or a plain scenario) from a JSON or TOML file; its name defaults to the file's stem."""
        path = Path(path)
        if path.suffix not in (".json", ".toml") or not path.is_file():
            raise ScenarioError("scenario", str(path), "an existing .json or .toml file")
        try:
            text = path.read_text(encoding="utf-8")
            data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError, RecursionError) as err:
            raise ScenarioError("scenario", str(path), f"valid UTF-8 {path.suffix[1:].upper()} ({err})") from None
        if not isinstance(data, dict):
            raise ScenarioError("scenario", str(path), f"a {path.suffix[1:].upper()} object of fields")
        data.setdefault("name", path.stem)
        return cls(data)

    # -- what it is -------------------------------------------------------------------------------------
    @property
    def random(self) -> bool:
        """Whether any field is drawn (False for a family of one)."""
        return (
            any(k in self.spec for k in _FAMILY_KEYS)
            or _has_distribution({k: v for k, v in self.spec.items() if k not in _MATRICES})
            or isinstance(self.spec.get("initial_positions"), dict)
        )

    @property
    def model(self) -> str:
        return self.spec["model"]

    def team_sizes(self) -> list[int]:
        """Every team size N a draw can have, ascending."""
        form = self.spec.get("formation")
        if form is None:
            return [len(self.spec["initial_positions"])]
        ((shape, params),) = form.items()
        return sorted(set(_support(params.get("N", 6), "formation.N", integer=True)))

    # -- drawing ----------------------------------------------------------------------------------------
    def draw(self, seed: int) -> Scenario:
        """The scenario of draw ``seed`` (a non-negative integer): a pure function of (family, seed)."""
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ScenarioError("seed", seed, "a non-negative integer draw seed")
        if self._plain is not None:
            return self._plain
        seed = int(seed)
        data = {k: v for k, v in copy.deepcopy(self.spec).items() if k not in _FAMILY_KEYS}
        model = data["model"]
        n = MODEL_DIMS[model]
        offsets = None
        if "formation" in self.spec:
            ((shape, params),) = self.spec["formation"].items()
            params = _sample_tree(dict(params), f"formation.{shape}", seed)
            N = params.pop("N", 6)
            offsets = formation_offsets(shape, N, n, _rng(seed, "formation"), field=f"formation.{shape}", **params)
            data["offsets"] = offsets.tolist()
        else:
            offsets = np.array(data["offsets"], dtype=np.float64)
        N = len(offsets)
        if "graph" in self.spec:
            params = _sample_tree(dict(self.spec["graph"]), "graph", seed)
            kind = params.pop("kind")
            data["K"] = graph_matrix(kind, N, _rng(seed, "graph"), offsets=offsets, field="graph", **params).tolist()
        q0 = data.get("initial_positions")
        if isinstance(q0, dict):
            ((how, params),) = q0.items()
            rng = _rng(seed, "initial_positions")
            if how == "box":
                data["initial_positions"] = starts_in_box(N, n, params, rng).tolist()
            else:
                params = _sample_tree(dict(params), "initial_positions.around", seed)
                data["initial_positions"] = starts_around(offsets, rng=rng, **params).tolist()
        for path in PER_AGENT:  # one draw per agent, each from its own stream
            table, _, key = path.rpartition(".")
            holder = data.get(table) if table else data
            if isinstance(holder, dict) and _is_each(holder.get(key)):
                holder[key] = [_sample_value(holder[key]["each"], f"{path}[{i}]", seed) for i in range(N)]
        rest = {k: v for k, v in data.items() if k not in _MATRICES}
        data.update(_sample_tree(rest, "", seed))
        data["name"] = f"{self.name}@{seed}"
        return Scenario.from_dict(data)

    def draws(self, seeds: Iterable[int]) -> list[Scenario]:
        return [self.draw(s) for s in seeds]

    def to_dict(self) -> dict:
        return copy.deepcopy(self.spec)

    def __repr__(self) -> str:
        return f"Family({self.name!r}, random={self.random})"

    # -- validation -------------------------------------------------------------------------------------
    def _check(self) -> None:
        spec = self.spec
        for key in ("model",):
            if key not in spec:
                raise ScenarioError(key, None, "a value (this field is required)")
        if not isinstance(spec["model"], str) or spec["model"] not in MODEL_DIMS:
            raise ScenarioError("model", spec["model"], f"one of {sorted(MODEL_DIMS)} (the model cannot be drawn)")
        if "formation" in spec:
            if "offsets" in spec:
                raise ScenarioError("offsets", spec["offsets"], "no offsets when a formation generates them")
            form = spec["formation"]
            if not isinstance(form, dict) or len(form) != 1 or next(iter(form)) not in FORMATIONS:
                raise ScenarioError(
                    "formation", form, f"one table {{shape = {{...}}}} with shape one of {sorted(FORMATIONS)}"
                )
            ((shape, params),) = form.items()
            if not isinstance(params, dict):
                raise ScenarioError(f"formation.{shape}", params, "a table of the shape's parameters")
            allowed = ("N", *FORMATIONS[shape])
            for key in params:
                if key not in allowed:
                    raise ScenarioError(
                        f"formation.{shape}.{key}", params[key], f"one of the parameters {list(allowed)}"
                    )
            sizes = _support(params.get("N", 6), f"formation.{shape}.N", integer=True)
            if min(sizes) < 2:
                raise ScenarioError(f"formation.{shape}.N", params.get("N"), "team sizes >= 2")
            if isinstance(spec.get("initial_positions"), list | tuple):
                raise ScenarioError(
                    "initial_positions",
                    spec["initial_positions"],
                    "a generator ({box = ...} or {around = ...}) when a formation sets N",
                )
            if isinstance(spec.get("initial_velocities"), list | tuple):
                raise ScenarioError(
                    "initial_velocities",
                    spec["initial_velocities"],
                    "no listed velocities when a formation sets N (they start at rest)",
                )
        elif "offsets" not in spec:
            raise ScenarioError("offsets", None, "a value, or a formation that generates them")
        if "graph" in spec:
            if "K" in spec:
                raise ScenarioError("K", spec["K"], "no K when a graph generates it")
            graph = spec["graph"]
            if not isinstance(graph, dict) or "kind" not in graph:
                raise ScenarioError("graph", graph, f"a table with a kind, one of {sorted(GRAPHS)}")
            if graph["kind"] not in GRAPHS:
                raise ScenarioError("graph.kind", graph["kind"], f"one of {sorted(GRAPHS)}")
            allowed = ("kind", "weight", "chord_weight", *GRAPHS[graph["kind"]])
            for key in graph:
                if key not in allowed:
                    raise ScenarioError(f"graph.{key}", graph[key], f"one of the parameters {list(allowed)}")
        elif "K" not in spec:
            raise ScenarioError("K", None, "a value, or a graph that generates it")
        q0 = spec.get("initial_positions")
        if q0 is None:
            raise ScenarioError("initial_positions", None, "a value or a generator ({box = ...} or {around = ...})")
        if isinstance(q0, dict) and (len(q0) != 1 or next(iter(q0)) not in ("box", "around")):
            raise ScenarioError("initial_positions", q0, "a matrix, {box = [[lo, hi], ...]} or {around = {spread = s}}")
        # every distribution well formed (unknown names, empty ranges, lo > hi) before any draw
        _walk_check({k: v for k, v in spec.items() if k not in _MATRICES and k not in _FAMILY_KEYS}, "")
        for key in _FAMILY_KEYS:
            if key in spec:
                _walk_check(spec[key], key)


# ---------------------------------------------------------------------------------------------------
# Distributions
# ---------------------------------------------------------------------------------------------------
def _rng(seed: int, path: str) -> np.random.Generator:
    """The stream of one field: seeded by the draw's seed and the field's path (stable across machines)."""
    return np.random.default_rng([seed, zlib.crc32(path.encode())])


def _is_distribution(value: Any) -> bool:
    return isinstance(value, dict) and len(value) == 1 and next(iter(value)) in DISTRIBUTIONS


def _has_distribution(tree: Any) -> bool:
    if _is_distribution(tree):
        return True
    if isinstance(tree, dict):
        return any(_has_distribution(v) for v in tree.values())
    return False


def _check_distribution(value: dict, path: str) -> None:
    ((kind, arg),) = value.items()
    if kind == "choice":
        if not isinstance(arg, list | tuple) or len(arg) == 0:
            raise ScenarioError(path, value, "choice = [a non-empty list of values]")
        for i, option in enumerate(arg):  # an option may be a distribution or a table of them
            if _is_distribution(option):
                _check_distribution(option, f"{path}[{i}]")
            elif isinstance(option, dict):
                _walk_check(option, f"{path}[{i}]")
        return
    if not isinstance(arg, list | tuple) or len(arg) != 2 or not all(_finite(x) for x in arg):
        raise ScenarioError(path, value, f"{kind} = [lo, hi] with finite numbers")
    lo, hi = arg
    if lo > hi:
        raise ScenarioError(path, value, f"{kind} = [lo, hi] with lo <= hi (an empty range)")
    if kind == "randint" and not all(isinstance(x, int) and not isinstance(x, bool) for x in arg):
        raise ScenarioError(path, value, "randint = [lo, hi] with integers")
    if kind == "loguniform" and lo <= 0:
        raise ScenarioError(path, value, "loguniform = [lo, hi] with 0 < lo <= hi")


def _is_each(value: Any) -> bool:
    return isinstance(value, dict) and len(value) == 1 and next(iter(value)) == "each"


def _sample_value(value: Any, path: str, seed: int) -> Any:
    """A distribution's draw on the stream of ``path``, or the value itself."""
    return _sample(value, path, seed) if _is_distribution(value) else value


def _walk_check(tree: Any, path: str) -> None:
    if path in PER_AGENT and _is_each(tree):
        inner = tree["each"]
        if isinstance(inner, dict) and not _is_distribution(inner):
            raise ScenarioError(f"{path}.each", inner, f"a value or a distribution, one of {list(DISTRIBUTIONS)}")
        if _is_distribution(inner):
            _check_distribution(inner, f"{path}.each")
        return
    if isinstance(tree, dict):
        if len(tree) == 1 and not _is_distribution(tree) and path and not _known_table(path):
            ((key, _),) = tree.items()
            raise ScenarioError(path, tree, f"a value or a distribution, one of {list(DISTRIBUTIONS)} (got '{key}')")
        if _is_distribution(tree):
            _check_distribution(tree, path)
            return
        for k, v in tree.items():
            _walk_check(v, f"{path}.{k}" if path else k)


def _known_table(path: str) -> bool:
    """Tables that hold fields rather than being one distribution."""
    head = path.split(".")[0].split("[")[0]  # "reference[1]": an option of a choice of reference tables
    return head in ("gains", "trigger", "perturbation", "channel", "reference", "formation", "graph") and (
        path.count(".") == 0 or (head == "formation" and path.count(".") == 1)
    )


def _finite(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float) and math.isfinite(x)


def _sample(value: dict, path: str, seed: int) -> Any:
    ((kind, arg),) = value.items()
    rng = _rng(seed, path)
    if kind == "choice":
        i = int(rng.integers(len(arg)))
        return _chosen(copy.deepcopy(arg[i]), f"{path}[{i}]", seed)
    lo, hi = arg
    if kind == "randint":
        return int(rng.integers(lo, hi + 1))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return float(rng.uniform(lo, hi))


def _chosen(option: Any, path: str, seed: int) -> Any:
    """A choice's option: a distribution, or a table holding some, is drawn in turn (own streams under
    ``path[i]``, so the choice's own draw is not reused); any other value is the draw itself."""
    if _is_distribution(option):
        return _sample(option, path, seed)
    if isinstance(option, dict):
        return _sample_tree(option, path, seed)
    return option


def _sample_tree(tree: dict, path: str, seed: int) -> dict:
    """``tree`` with every distribution replaced by its draw; a list [lo, hi] for ``N`` is an integer range."""
    out = {}
    for k, v in tree.items():
        p = f"{path}.{k}" if path else k
        if k == "N" and path.startswith("formation") and isinstance(v, list | tuple):
            v = {"randint": list(v)}
        if _is_distribution(v):
            out[k] = _sample(v, p, seed)
        elif isinstance(v, dict) and not p.startswith("initial_positions"):
            out[k] = _sample_tree(v, p, seed)
        else:
            out[k] = v
    return out


def _support(value: Any, path: str, *, integer: bool = False) -> list:
    """Every value a field can take (for integer fields: N)."""
    if isinstance(value, list | tuple):
        value = {"randint": list(value)}
    if _is_distribution(value):
        _check_distribution(value, path)
        ((kind, arg),) = value.items()
        if kind == "choice":
            vals = list(arg)
        elif kind == "randint":
            vals = list(range(arg[0], arg[1] + 1))
        else:
            raise ScenarioError(path, value, "an integer, an inclusive range [lo, hi], randint or choice")
    else:
        vals = [value]
    if integer and not all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in vals):
        raise ScenarioError(path, value, "integers")
    return vals
