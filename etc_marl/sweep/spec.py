"""A sweep's specification: the TOML file ``etc-marl sweep SPEC.toml`` reads (docs/SWEEPS.md), checked and
expanded into batches.

A sweep is the product scenarios × grid × policies × seeds::

    name = "dmax-eta"                     # default: the file's stem
    scenario = "di-formation"             # a preset, a family, a .json/.toml file (relative to the spec), or a list

    [seeds]
    first = 1000000                       # default: 1 000 000 for a scenario, 5 000 000 for a family (as compare)
    count = 20                            # episodes per point; over a family, draws (seed k: the draw and its episode)
    per_batch = 20                        # episodes per batch (default: count)

    [grid]                                # scenario or family fields (dotted paths), each a list of values
    "perturbation.dmax" = [2.0, 6.0]
    "trigger.eta" = [{ loguniform = [0.5, 5] }, 10.0]   # a value may be a family distribution

    [policies]                            # a name of etc_marl.baselines.spec, its knob values (or true: no knob)
    always = true
    analytic = [1.0, 5.0]                 # η; analytic = true: the scenario's η
    periodic = [5, 10, 20]
    learned = ["policies/x.npz"]          # files relative to the spec

Every point of scenarios × grid (a *variant*: the scenario with those fields set) meets every policy point on
the same seeds, so the comparison is paired seed by seed, as ``etc-marl compare`` pairs its draws. A batch
is one variant, one policy point and ``per_batch`` consecutive seeds: the unit that runs in one simulator
call chain (:func:`etc_marl.analysis.family_compare.run_draws`) and is written to one Parquet file. Its key
is a hash of everything its rows depend on (the variant's fields, the policy and its file's bytes, the seeds,
the package version), so a resumed sweep reuses exactly the batches whose inputs did not change.

Bad fields raise a ValueError (a :class:`~etc_marl.scenario.ScenarioError` for scenario fields) naming the
field, the value and what was expected.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etc_marl.analysis.compare import HELD_OUT_SEED
from etc_marl.analysis.family_compare import FAMILY_SEED, as_family
from etc_marl.baselines.base import Policy
from etc_marl.baselines.spec import policy_from_spec
from etc_marl.scenario import Scenario, ScenarioError
from etc_marl.scenario.family import Family

__all__ = ["POLICY_KINDS", "Batch", "PolicyPoint", "SweepSpec", "Variant", "load_spec"]

KEYS = ("name", "scenario", "seeds", "grid", "policies")
SEED_KEYS = ("first", "count", "per_batch")
#: the policies a sweep names, as :func:`etc_marl.baselines.spec.policy_from_spec` builds them
POLICY_KINDS = ("ctc", "analytic", "always", "never", "periodic", "static", "relative", "dynamic", "random")
FILE_KINDS = ("learned", "schedule")
#: the kinds that may be given as ``true`` (no knob; analytic: at the scenario's η)
NO_KNOB = ("ctc", "analytic", "always", "never")
#: at most this many episodes in one sweep (the product), so that a typo does not plan a year of work
MAX_EPISODES = 100_000_000


def _err(field_: str, value: Any, expected: str) -> ValueError:
    return ValueError(f"{field_}: got {value!r}, expected {expected}")


@dataclass(frozen=True)
class PolicyPoint:
    """One policy point: ``spec`` is what :func:`~etc_marl.baselines.spec.policy_from_spec` reads (a file's path
    absolute), ``label`` the spec as the file gave it, ``digest`` the file's hash (learned and schedule)."""

    kind: str
    spec: str
    label: str
    digest: str = ""

    def build(self) -> Policy:
        return policy_from_spec(self.spec)


@dataclass
class Variant:
    """One point of scenarios × grid: the scenario (or family) as given and the grid's values set in it."""

    index: int
    scenario: str  # as the spec names it
    values: dict[str, Any]  # grid field → value
    family: Family
    seeds: range

    def draws(self) -> list[Scenario]:
        """The scenario of each seed (a plain scenario: itself every time)."""
        return self.family.draws(self.seeds)


@dataclass
class Batch:
    """One variant, one policy point, the seeds ``seeds`` (draws ``first_draw`` …); ``key`` names its file."""

    index: int
    variant: Variant
    point: PolicyPoint
    first_draw: int
    seeds: list[int]
    key: str = ""


@dataclass
class SweepSpec:
    """A checked sweep specification (module docstring); ``base`` is the folder file paths are relative to."""

    name: str
    scenarios: list[str]
    grid: dict[str, list]
    policies: list[PolicyPoint]
    count: int
    per_batch: int
    first_seed: int | None = None
    base: Path = field(default_factory=Path)
    _variants: list[Variant] | None = field(default=None, repr=False, compare=False)

    # -- reading ---------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict, base: str | Path = ".", name: str | None = None) -> SweepSpec:
        """A spec from a TOML file's content (module docstring); ``base``: the folder paths are relative to."""
        base = Path(base)
        if not isinstance(data, dict):
            raise _err("<root>", data, "a table of sweep fields " + str(KEYS))
        for k in data:
            if k not in KEYS:
                raise _err(k, data[k], f"no such field: a sweep has the fields {KEYS}")
        nm = data.get("name", name or "sweep")
        if not isinstance(nm, str) or not nm.strip():
            raise _err("name", nm, "a non-empty string")
        scenarios = _scenarios(data.get("scenario"), base)
        count, per_batch, first = _seeds(data.get("seeds", {}))
        grid = _grid(data.get("grid", {}))
        policies = _policies(data.get("policies"), base)
        total = len(scenarios) * math.prod(len(v) for v in grid.values()) * len(policies) * count
        if total > MAX_EPISODES:
            raise _err("seeds.count", count, f"a sweep of at most {MAX_EPISODES:,} episodes (this one: {total:,})")
        spec = cls(nm, scenarios, grid, policies, count, per_batch, first, base)
        spec.variants()  # every scenario and grid value checked before any work
        return spec

    # -- expanding -------------------------------------------------------------------------------------
    def variants(self) -> list[Variant]:
        """Every point of scenarios × grid, the grid's last field varying fastest."""
        if self._variants is not None:
            return self._variants
        out = []
        names = list(self.grid)
        for sc_name in self.scenarios:
            base_fam = as_family(_resolve(sc_name, self.base))
            first = self.first_seed
            if first is None:
                first = FAMILY_SEED if base_fam.random else HELD_OUT_SEED
            seeds = range(first, first + self.count)
            for combo in itertools.product(*(self.grid[n] for n in names)):
                values = dict(zip(names, combo, strict=True))
                fam = _with_values(base_fam, values, sc_name)
                out.append(Variant(len(out), sc_name, values, fam, seeds))
        self._variants = out
        return out

    def batches(self) -> list[Batch]:
        """Variants × policies × chunks of ``per_batch`` seeds, in that order, each with its key."""
        from etc_marl import __version__

        out = []
        for v in self.variants():
            fam = json.dumps(v.family.to_dict(), sort_keys=True, default=str)
            for p in self.policies:
                for lo in range(0, self.count, self.per_batch):
                    seeds = list(v.seeds[lo : lo + self.per_batch])
                    ident = {
                        "version": __version__,
                        "table": TABLE_FORMAT,
                        "scenario": v.scenario,
                        "name": v.family.name,
                        "values": v.values,
                        "family": fam,
                        "policy": p.label,
                        "digest": p.digest,
                        "first_draw": lo,
                        "seeds": seeds,
                    }
                    key = hashlib.sha1(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:16]
                    out.append(Batch(len(out), v, p, lo, seeds, key))
        return out

    def to_dict(self) -> dict:
        """The spec as read (paths as given), for the output folder's ``sweep.json``."""
        return {
            "name": self.name,
            "scenario": list(self.scenarios),
            "seeds": {"first": self.first_seed, "count": self.count, "per_batch": self.per_batch},
            "grid": copy.deepcopy(self.grid),
            "policies": [p.label for p in self.policies],
        }


#: the layout of a batch's table; part of every batch's key, so a change of layout reruns the batches
TABLE_FORMAT = 1


def load_spec(path: str | Path) -> SweepSpec:
    """The sweep of a TOML file (its name defaulting to the file's stem; paths in it relative to its folder)."""
    path = Path(path)
    if path.suffix != ".toml" or not path.is_file():
        raise _err("spec", str(path), "an existing .toml file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise _err("spec", str(path), f"valid UTF-8 TOML ({err})") from None
    return SweepSpec.from_dict(data, path.parent, name=path.stem)


# ---------------------------------------------------------------------------------------------------
# The fields
# ---------------------------------------------------------------------------------------------------
def _scenarios(value: Any, base: Path) -> list[str]:
    if value is None:
        raise _err("scenario", value, "a preset, a family or a .json/.toml file, or a list of them")
    items = value if isinstance(value, list) else [value]
    if not items:
        raise _err("scenario", value, "at least one scenario")
    out = []
    for i, item in enumerate(items):
        where = "scenario" if not isinstance(value, list) else f"scenario[{i}]"
        if not isinstance(item, str) or not item:
            raise _err(where, item, "a preset, a family or a .json/.toml file name")
        out.append(item)
        try:
            as_family(_resolve(item, base))
        except ScenarioError as err:
            if err.field == "scenario":
                raise _err(where, item, err.expected) from None
            raise ValueError(f"{where} {item}: {err}") from None
    if len(set(out)) != len(out):
        raise _err("scenario", value, "each scenario once")
    return out


def _resolve(name: str, base: Path) -> str:
    """A scenario as :func:`~etc_marl.analysis.family_compare.as_family` reads it: a file relative to the spec's
    folder (the table and the batch keys keep the name as the spec gives it)."""
    return str(base / name) if name.endswith((".json", ".toml")) else name


def _int(where: str, x: Any, lo: int) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or x < lo:
        raise _err(where, x, f"an integer >= {lo}")
    return x


def _seeds(value: Any) -> tuple[int, int, int | None]:
    if not isinstance(value, dict):
        raise _err("seeds", value, "a table with " + ", ".join(SEED_KEYS))
    for k in value:
        if k not in SEED_KEYS:
            raise _err(f"seeds.{k}", value[k], f"no such field: seeds has {SEED_KEYS}")
    count = _int("seeds.count", value.get("count", 20), 1)
    per_batch = _int("seeds.per_batch", value.get("per_batch", count), 1)
    first = value.get("first")
    if first is not None:
        first = _int("seeds.first", first, 0)
    return count, min(per_batch, count), first


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    # TOML's dotted keys (perturbation.dmax = [...]) arrive as nested tables; quoted ones as one key
    if isinstance(value, dict):
        if not value:
            raise _err(f"grid.{prefix}" if prefix else "grid", value, "fields, each a list of values")
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else k, v, out)
        return
    out[prefix] = value


def _grid(value: Any) -> dict[str, list]:
    if not isinstance(value, dict):
        raise _err("grid", value, "a table of scenario fields, each a list of values")
    flat: dict[str, Any] = {}
    if value:
        _flatten("", value, flat)
    for k, v in flat.items():
        if not isinstance(v, list) or not v:
            raise _err(f"grid.{k}", v, "a non-empty list of values (one per grid point)")
        if k in ("name", "model"):
            raise _err(f"grid.{k}", v, "a field other than name and model (sweep those with scenario = [...])")
    return flat


def _policies(value: Any, base: Path) -> list[PolicyPoint]:
    kinds = POLICY_KINDS + FILE_KINDS
    if not isinstance(value, dict) or not value:
        raise _err("policies", value, f"a table of policies, each a list of knob values (or true), from {kinds}")
    out: list[PolicyPoint] = []
    for kind, knobs in value.items():
        where = f"policies.{kind}"
        if kind not in kinds:
            raise _err(where, knobs, f"a policy from {kinds}")
        if knobs is True:
            if kind not in NO_KNOB:
                raise _err(where, knobs, f"a list of knob values ({kind} needs one; true only for {NO_KNOB})")
            specs = [kind]
        elif isinstance(knobs, list) and knobs and kind not in ("ctc", "always", "never"):
            specs = []
            for x in knobs:
                number = isinstance(x, int | float) and not isinstance(x, bool)
                ok = isinstance(x, str) if kind in FILE_KINDS else number
                if not ok:
                    what = "file paths" if kind in FILE_KINDS else "numbers"
                    raise _err(where, knobs, f"a non-empty list of {what}")
                specs.append(f"{kind}:{x}")
        else:
            knobless = kind in ("ctc", "always", "never")
            raise _err(where, knobs, "true" if knobless else "a non-empty list of knob values")
        for s in specs:
            label, digest = s, ""
            if kind in FILE_KINDS:
                path = (base / s.partition(":")[2]).resolve()
                s = f"{kind}:{path}"
                try:
                    digest = hashlib.sha1(path.read_bytes()).hexdigest()[:12]
                except OSError as err:
                    raise _err(where, label.partition(":")[2], f"an existing file ({err.strerror})") from None
            point = PolicyPoint(kind, s, label, digest)
            try:
                point.build()  # a bad knob or file is answered before any work
            except (ValueError, OSError) as err:
                raise ValueError(f"{where}: {err}") from None
            if any(p.label == label for p in out):
                raise _err(where, knobs, "each knob value once")
            out.append(point)
    return out


def _with_values(fam: Family, values: dict[str, Any], sc_name: str) -> Family:
    """``fam`` with the grid's ``values`` set (dotted paths into its fields), re-validated."""
    if not values:
        return fam
    data = fam.to_dict()
    for path, v in values.items():
        target = data
        parts = path.split(".")
        for i, part in enumerate(parts[:-1]):
            sub = target.get(part)
            if sub is None:
                sub = target[part] = {}
            if not isinstance(sub, dict):
                raise _err(f"grid.{path}", v, f"a field inside a table, but {'.'.join(parts[: i + 1])} is {sub!r}")
            target = sub
        target[parts[-1]] = copy.deepcopy(v)
    try:
        out = Family(data, name=fam.name)  # a plain scenario (no field drawn) is validated as one
    except ScenarioError as err:
        shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        raise ValueError(f"grid ({shown}) on scenario {sc_name}: {err}") from None
    return out


def variant_columns(spec: SweepSpec) -> dict[str, str]:
    """The grid's columns in the table and their type: "float" (numbers), "bool", "str", else "json"."""
    out = {}
    for k, vals in spec.grid.items():
        if all(isinstance(v, bool) for v in vals):
            out[k] = "bool"
        elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
            out[k] = "float"
        elif all(isinstance(v, str) for v in vals):
            out[k] = "str"
        else:
            out[k] = "json"
    return out
