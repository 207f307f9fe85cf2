"""Fuzz the scenario inputs: every input must be answered with a Scenario or a clean ScenarioError.

A seeded mutation harness. Each case is either a scenario dict (a preset's ``to_dict()`` with one to three
mutations: wrong types, huge / tiny / negative / NaN / infinite numbers, 400-digit integers, booleans and
strings in matrices, wrong shapes, missing and unknown keys, a different team size or model) or a file
(random bytes, JSON that is not an object, nesting 10⁵ deep, text that is not UTF-8, truncated JSON/TOML,
a directory, a missing path). A case is

- ``valid``: accepted, and a short simulation (``BatchSimulator(sc, 1)``, reset and a few slots of
  ``sim.step(sim.trigger())``) gives finite ``sim.P`` and ``sim.sides`` (or flags ``sim.diverged``);
- ``error``: refused with a :class:`etc_marl.ScenarioError`;
- ``crash``: any other exception, from validation or from the simulation;
- ``nonfinite``: accepted, but the simulation gives a non-finite P or side without flagging divergence.

The harness passes when there is no crash and no nonfinite case. ``tests/test_fuzz_scenario.py`` runs it
with a few hundred cases; this script with as many as asked::

    python examples/fuzz_inputs.py --cases 10000 --seed 0

Every draw flows from ``--seed`` (one ``random.Random`` per case, seeded by (seed, case index)), so a
failing case is reproduced by its index alone: ``--only INDEX`` reruns it and prints its input.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import random
import string
import sys
import tempfile
import traceback
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from etc_marl import PRESETS, Scenario, ScenarioError, load_scenario, preset, resolve_scenario
from etc_marl.core.simulator import BatchSimulator

#: Slots stepped after reset for an accepted scenario (reset integrates slot 0).
SIM_SLOTS = 3

_BASE = {name: preset(name).to_dict() for name in PRESETS}
_SCALARS = [
    "model",
    "estimator",
    "T",
    "dt",
    "substeps",
    "mismatch",
    "allow_outside_theorem",
    "name",
    "gains.kp",
    "gains.kg",
    "gains.ks",
    "gains.k0",
    "gains.b",
    "gains.gamma",
    "gains.kM",
    "gains.kC",
    "gains.projection",
    "trigger.eta",
    "trigger.eta2",
    "perturbation.dmax",
    "perturbation.frame",
    "reference.kind",
    "reference.mode",
]
_NUMBERS = [
    p
    for p in _SCALARS
    if p.split(".")[-1]
    in ("T", "dt", "mismatch", "kp", "kg", "ks", "k0", "b", "gamma", "kM", "kC", "eta", "eta2", "dmax")
]
_MATRICES = ["initial_positions", "initial_velocities", "offsets", "K"]
_TABLES = ["gains", "trigger", "perturbation", "reference"]


def _deep(depth: int) -> list:
    x: list = []
    for _ in range(depth):
        x = [x]
    return x


def weird_value(rng: random.Random) -> Any:
    """A value from the edges: beyond float64, denormal, non-finite, the ranges' ends, wrong types."""
    pool: list[Callable[[], Any]] = [
        lambda: 10**400,
        lambda: -(10**400),
        lambda: 10**30,
        lambda: 2**63,
        lambda: 10**6,
        lambda: 10**6 + 1,
        lambda: 1e300,
        lambda: -1e300,
        lambda: 1.7e308,
        lambda: 5e-324,
        lambda: -5e-324,
        lambda: 1e-12,
        lambda: math.nan,
        lambda: math.inf,
        lambda: -math.inf,
        lambda: -0.0,
        lambda: 0,
        lambda: 0.0,
        lambda: -1,
        lambda: 1,
        lambda: 1e6,
        lambda: 1e6 * (1 + 1e-15),
        lambda: 1e4,
        lambda: 1e4 + 1e-9,
        lambda: 1e5 + 1,
        lambda: 1e-6,
        lambda: 9.99e-7,
        lambda: 1000,
        lambda: 1001,
        lambda: 1024,
        lambda: 1025,
        lambda: 0.999999,
        lambda: True,
        lambda: False,
        lambda: "1.5",
        lambda: "",
        lambda: "DI",
        lambda: "SS",
        lambda: "x" * 5000,
        lambda: "\x00",
        lambda: "é∞",
        lambda: None,
        lambda: [],
        lambda: {},
        lambda: [1.0],
        lambda: [[1.0]],
        lambda: {"kp": 1.0},
        lambda: _deep(rng.choice([50, 5000, 100_000])),
        lambda: np.float64(1e300),
        lambda: np.float32(3.5),
        lambda: np.int64(2**62),
        lambda: np.bool_(True),
        lambda: np.nan,
        lambda: complex(1, 2),
        lambda: b"bytes",
        lambda: object(),
        lambda: (1, 2),
        lambda: {1, 2},
        lambda: rng.uniform(-1e3, 1e3),
        lambda: float(f"1e{rng.randint(-330, 330)}"),
        lambda: -(10.0 ** rng.uniform(-9, 9)),
        lambda: rng.randint(-(10**9), 10**9),
    ]
    return rng.choice(pool)()


def plausible_value(rng: random.Random, path: str, data: dict) -> Any:
    """A value likely to be accepted, so that the accepted branch (the simulation) is exercised too."""
    dt = data.get("dt", 0.01) if isinstance(data.get("dt"), float) else 0.01
    choices: dict[str, Callable[[], Any]] = {
        "T": lambda: dt * rng.randint(1, 60),
        "dt": lambda: rng.choice([0.005, 0.01, 0.02]),
        "substeps": lambda: rng.randint(1, 12),
        "mismatch": lambda: rng.uniform(0.0, 0.9),
        "allow_outside_theorem": lambda: rng.random() < 0.5,
        "estimator": lambda: rng.choice(["constant", "accurate"]),
        "trigger.eta": lambda: rng.uniform(0.0, 100.0),
        "trigger.eta2": lambda: 10.0 ** rng.uniform(-3, 3),
        "perturbation.dmax": lambda: rng.uniform(0.0, 100.0),
        "gains.gamma": lambda: rng.uniform(0.0, 2.0),
        "perturbation.frame": lambda: rng.choice(["earth", "body"]),
        "gains.projection": lambda: rng.random() < 0.5,
        "reference.mode": lambda: rng.choice(["velocity", "position"]),
        "name": lambda: rng.choice(["a", "b c"]),
    }
    if path in choices:
        return choices[path]()
    cur = _get(data, path)
    if _is_num(cur):
        return cur * 10.0 ** rng.uniform(-1, 1)
    return 10.0 ** rng.uniform(-2, 2)


def _is_num(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _get(data: Any, path: str) -> Any:
    for part in path.split("."):
        if not isinstance(data, dict):
            return None
        data = data.get(part)
    return data


def _set(data: dict, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for part in parents:
        if not isinstance(data.get(part), dict):
            data[part] = {}
        data = data[part]
    data[leaf] = value


def _delete(data: dict, path: str) -> None:
    *parents, leaf = path.split(".")
    for part in parents:
        data = data.get(part)
        if not isinstance(data, dict):
            return
    data.pop(leaf, None)


def _typo(rng: random.Random, key: str) -> str:
    k = list(key)
    op = rng.randrange(3)
    i = rng.randrange(len(k))
    if op == 0:
        k.insert(i, rng.choice(string.ascii_lowercase))
    elif op == 1 and len(k) > 1:
        del k[i]
    else:
        k[i] = rng.choice(string.ascii_lowercase + "_")
    return "".join(k)


def _resize(rng: random.Random, data: dict) -> str:
    """Change the team size consistently: a sub-team of the preset, or a ring of up to 40 agents."""
    n = 3 if data.get("model") == "SS" else 2
    if rng.random() < 0.5:
        keep = sorted(rng.sample(range(6), rng.randint(2, 6)))
        for key in ("initial_positions", "initial_velocities", "offsets"):
            if isinstance(data.get(key), list):
                data[key] = [data[key][i] for i in keep]
        data["K"] = [[data["K"][i][j] for j in keep] for i in keep]
        return f"sub-team {keep}"
    N = rng.randint(2, 40)
    data["initial_positions"] = [[rng.uniform(-6, 6) for _ in range(n)] for _ in range(N)]
    data["initial_velocities"] = [[rng.uniform(-1, 1) for _ in range(n)] for _ in range(N)]
    data["offsets"] = [
        [2 * math.cos(2 * math.pi * i / N), 2 * math.sin(2 * math.pi * i / N)] + [0.0] * (n - 2) for i in range(N)
    ]
    K = [[0.0] * N for _ in range(N)]
    for i in range(N):
        j = (i + 1) % N
        if i != j:
            K[i][j] = K[j][i] = 0.185
    data["K"] = K
    return f"ring of {N}"


def _switch_model(data: dict) -> str:
    """DI ↔ SS with the matrices' columns adjusted (the gains stay: often outside Theorem 1)."""
    to_ss = data.get("model") == "DI"
    data["model"] = "SS" if to_ss else "DI"
    for key in ("initial_positions", "initial_velocities", "offsets"):
        if isinstance(data.get(key), list):
            data[key] = [list(r) + [0.0] if to_ss else list(r)[:2] for r in data[key]]
    if not to_ss and isinstance(data.get("perturbation"), dict):
        data["perturbation"]["frame"] = "earth"
    return "model switched"


def mutate(rng: random.Random, data: dict) -> str:
    """Apply one mutation to ``data`` in place; returns what was done."""
    kind = rng.choices(
        [
            "weird",
            "extreme",
            "plausible",
            "entry",
            "matrix",
            "delete",
            "unknown",
            "table",
            "resize",
            "model",
            "numpy",
            "reference",
        ],
        weights=[25, 8, 25, 12, 8, 5, 5, 3, 5, 3, 3, 3],
    )[0]
    if kind == "extreme":  # a finite float far from the paper's values in a number field
        path = rng.choice(_NUMBERS)
        value = rng.choice([1e300, 1.7e308, 5e-324, 1e-300, 1e30, 1e-30, 1e7, 1e-7]) * rng.choice([1.0, 1.0, -1.0])
        _set(data, path, value)
        return f"{path} = {value!r}"
    if kind in ("weird", "plausible"):
        path = rng.choice(_SCALARS)
        value = weird_value(rng) if kind == "weird" else plausible_value(rng, path, data)
        _set(data, path, value)
        return f"{path} = {_brief(value)}"
    if kind == "entry":
        key = rng.choice(_MATRICES)
        m = data.get(key)
        if not isinstance(m, list) or not m or not isinstance(m[0], list) or not m[0]:
            return "entry: no matrix"
        i = rng.randrange(len(m))
        j = rng.randrange(len(m[i])) if isinstance(m[i], list) and m[i] else 0
        if isinstance(m[i], list) and m[i]:
            m[i][j] = weird_value(rng)
            return f"{key}[{i}][{j}] = {_brief(m[i][j])}"
        return "entry: ragged"
    if kind == "matrix":
        key = rng.choice(_MATRICES)
        m = data.get(key)
        op = rng.choice(
            ["drop_row", "drop_col", "transpose", "flatten", "wrap", "empty", "scale", "array", "bools", "strings"]
        )
        if not isinstance(m, list) or not all(isinstance(r, list) for r in m):
            data[key] = weird_value(rng)
            return f"{key} = weird"
        if op == "drop_row" and m:
            m.pop(rng.randrange(len(m)))
        elif op == "drop_col":
            data[key] = [r[:-1] for r in m]
        elif op == "transpose":
            data[key] = [list(c) for c in zip(*m, strict=False)]
        elif op == "flatten":
            data[key] = [x for r in m for x in r]
        elif op == "wrap":
            data[key] = [m]
        elif op == "empty":
            data[key] = []
        elif op == "scale":
            f = float(f"1e{rng.randint(-330, 330)}") * rng.choice([1, -1])
            data[key] = [[x * f for x in r] for r in m]
        elif op == "array":
            data[key] = np.array(m)
        elif op == "bools":
            data[key] = [[bool(x) for x in r] for r in m]
        else:
            data[key] = [[str(x) for x in r] for r in m]
        return f"{key}: {op}"
    if kind == "delete":
        path = rng.choice(_SCALARS + _MATRICES + _TABLES)
        _delete(data, path)
        return f"del {path}"
    if kind == "unknown":
        if rng.random() < 0.5:
            key = _typo(rng, rng.choice(list(data) or ["model"]))
            data[key] = weird_value(rng)
            return f"unknown top-level {key!r}"
        table = rng.choice(["gains", "trigger", "perturbation"])
        if isinstance(data.get(table), dict):
            key = _typo(rng, rng.choice(list(data[table]) or ["x"]))
            data[table][key] = 1.0
            return f"unknown {table}.{key}"
        return "unknown: no table"
    if kind == "table":
        key = rng.choice(_TABLES)
        data[key] = weird_value(rng)
        return f"{key} = {_brief(data[key])}"
    if kind == "resize":
        return _resize(rng, data)
    if kind == "model":
        return _switch_model(data)
    if kind == "numpy":
        path = rng.choice(["T", "dt", "substeps", "trigger.eta", "gains.kp", "perturbation.dmax", "mismatch"])
        cur = _get(data, path)
        if isinstance(cur, int) and not isinstance(cur, bool):
            value: Any = np.int64(cur)
        elif isinstance(cur, float):
            value = rng.choice([np.float64, np.float32])(cur)
        else:
            value = np.float64(1.0)
        _set(data, path, value)
        return f"{path} as {type(value).__name__}"
    # reference: add or remove tracking, with or without k0
    if data.get("reference") is None:
        data["reference"] = {"kind": "paper", "mode": rng.choice(["velocity", "position"])}
        if rng.random() < 0.7:
            _set(data, "gains.k0", rng.uniform(0.1, 3.0))
        return "reference added"
    data.pop("reference", None)
    if rng.random() < 0.7:
        _set(data, "gains.k0", 0.0)
    return "reference removed"


def _brief(value: Any) -> str:
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 — repr of a 10⁵-deep list
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 40 else text[:37] + "..."


def dict_case(rng: random.Random) -> tuple[Any, str]:
    """A mutated preset dict (sometimes not a dict at all)."""
    if rng.random() < 0.02:
        value = weird_value(rng)
        return value, f"root = {_brief(value)}"
    name = rng.choice(PRESETS)
    data = copy.deepcopy(_BASE[name])
    labels = [name]
    for _ in range(rng.choice([1, 1, 1, 2, 2, 3])):
        try:
            labels.append(mutate(rng, data))
        except (TypeError, ValueError, IndexError, KeyError, AttributeError):
            # a structural mutation on an earlier one's wreck (e.g. switching the model of a flattened
            # matrix): the generator's own limitation, not the system under test
            labels.append("mutation skipped")
    return data, "; ".join(labels)


def _dump_json(data: Any) -> str | None:
    try:
        return json.dumps(data, default=str)
    except (RecursionError, ValueError, TypeError):
        return None


#: the kinds of file case, each label starting with its kind (a spec case's is resolve_scenario(…))
FILE_KINDS = (
    "bytes",
    "non-object",
    "deep",
    "encoding",
    "truncated",
    "mutated",
    "toml-token",
    "directory",
    "missing",
    "spec",
)


def file_case(rng: random.Random, tmp: Path, index: int) -> tuple[Callable[[], Scenario], str]:
    """A file (or path) for load_scenario / resolve_scenario, and what it holds."""
    suffix = rng.choice([".json", ".toml"])
    path = tmp / f"case{index}{suffix}"
    kind = rng.choice(FILE_KINDS)
    text: str | bytes | None = None
    if kind == "bytes":
        text = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 400)))
    elif kind == "non-object":
        text = rng.choice(["[]", "42", "null", '"x"', "true", "1e400", "[" + "1," * 10 + "1]", "", "   "])
        if suffix == ".toml":
            text = rng.choice(["", "x", "[[a]]", "a = [", "= 1", "a = 1\na = 2"])
    elif kind == "deep":
        depth = rng.choice([1000, 100_000])
        if suffix == ".json":
            text = rng.choice(
                [
                    "[" * depth + "]" * depth,
                    '{"a":' * depth + "1" + "}" * depth,
                    '{"T": ' + "[" * depth + "]" * depth + "}",
                ]
            )
        else:
            text = "a = " + "[" * depth + "]" * depth
    elif kind == "encoding":
        base = preset(rng.choice(PRESETS)).replace(name="é-ü")
        doc = base.to_json() if suffix == ".json" else base.to_toml()
        text = doc.encode(rng.choice(["latin-1", "utf-16", "utf-32"]))
    elif kind == "truncated":
        sc = preset(rng.choice(PRESETS))
        doc = sc.to_json() if suffix == ".json" else sc.to_toml()
        text = doc[: rng.randrange(len(doc) + 1)]
    elif kind == "mutated":
        data, label = dict_case(rng)
        text = _dump_json(data)
        suffix = ".json"
        path = path.with_suffix(".json")
        if text is None:
            text = "{}"
        kind = f"mutated ({label})"
    elif kind == "toml-token":
        doc = preset(rng.choice(PRESETS)).to_toml()
        nums = [i for i, line in enumerate(doc.splitlines()) if " = " in line]
        lines = doc.splitlines()
        i = rng.choice(nums)
        key = lines[i].split(" = ")[0]
        token = rng.choice(
            [
                "1e400",
                "nan",
                "inf",
                "-inf",
                "9" * 5000,
                "true",
                '"1.5"',
                "[]",
                "{}",
                "0x7fffffffffffffff",
                "[" * 3000 + "]" * 3000,
                "1979-05-27",
            ]
        )
        lines[i] = f"{key} = {token}"
        text = "\n".join(lines) + "\n"
        suffix = ".toml"
        path = path.with_suffix(".toml")
        kind = f"toml-token {key} = {token[:20]}"
    elif kind == "directory":
        path.mkdir()
    elif kind == "missing":
        pass
    else:  # spec: odd arguments to resolve_scenario
        spec = rng.choice(
            [
                42,
                None,
                b"di-formation",
                ["di-formation"],
                "x" * 5000 + ".json",
                "a\x00b.json",
                "no-such-preset",
                "",
                str(tmp),
            ]
        )
        return (lambda: resolve_scenario(spec)), f"resolve_scenario({_brief(spec)})"
    if text is not None:
        if isinstance(text, str):
            path.write_text(text, encoding="utf-8")
        else:
            path.write_bytes(text)
    loader = load_scenario if rng.random() < 0.5 else resolve_scenario
    return (lambda: loader(path)), f"file {kind}{suffix}"


@dataclass
class Outcome:
    kind: str  # "valid" | "error" | "crash" | "nonfinite"
    label: str
    detail: str = ""


def _finite(sim: BatchSimulator) -> bool:
    return bool(np.all(np.isfinite(sim.P)) and np.all(np.isfinite(sim.sides)))


def check_scenario(sc: Scenario, seed: int, slots: int = SIM_SLOTS) -> str:
    """'valid' or 'nonfinite': a short simulation of an accepted scenario."""
    sim = BatchSimulator(sc, 1)
    sim.reset(seed)
    for k in range(slots + 1):
        if not sim.diverged.any() and not _finite(sim):
            return "nonfinite"
        if k == slots or sim.done:
            break
        sim.step(sim.trigger())
    return "valid"


def run_case(seed: int, index: int, tmp: Path, slots: int = SIM_SLOTS) -> Outcome:
    """Case ``index`` of the run seeded ``seed``: draw it, validate it, simulate it when accepted."""
    rng = random.Random(f"{seed}:{index}")
    if rng.random() < 0.7:
        data, label = dict_case(rng)
        build: Callable[[], Scenario] = lambda: Scenario.from_dict(data)  # noqa: E731
    else:
        build, label = file_case(rng, tmp, index)
    try:
        sc = build()
    except ScenarioError as err:
        return Outcome("error", label, str(err)[:200])
    except Exception as err:  # noqa: BLE001 — the point: anything else is a crash
        return Outcome("crash", label, f"{type(err).__name__}: {err!s:.200}\n{traceback.format_exc(limit=-3)}")
    try:
        kind = check_scenario(sc, index, slots)
    except Exception as err:  # noqa: BLE001
        return Outcome(
            "crash", label, f"simulation: {type(err).__name__}: {err!s:.200}\n{traceback.format_exc(limit=-3)}"
        )
    return Outcome(kind, label)


@dataclass
class Report:
    counts: Counter = field(default_factory=Counter)
    failures: list[tuple[int, Outcome]] = field(default_factory=list)
    warned: int = 0  # cases that emitted a RuntimeWarning (numpy overflow etc.): reported, not a failure

    @property
    def ok(self) -> bool:
        return self.counts["crash"] == 0 and self.counts["nonfinite"] == 0


def run(
    cases: int, seed: int = 0, slots: int = SIM_SLOTS, start: int = 0, progress: Callable[[int], None] | None = None
) -> Report:
    """Cases start … start + cases − 1 of the run seeded ``seed``."""
    report = Report()
    with tempfile.TemporaryDirectory(prefix="etc_marl_fuzz_") as d:
        tmp = Path(d)
        for index in range(start, start + cases):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                out = run_case(seed, index, tmp, slots)
            report.warned += any(issubclass(w.category, RuntimeWarning) for w in caught)
            report.counts[out.kind] += 1
            if out.kind in ("crash", "nonfinite"):
                report.failures.append((index, out))
            if progress is not None:
                progress(index)
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--slots", type=int, default=SIM_SLOTS, help="slots simulated after reset for accepted cases")
    ap.add_argument("--only", type=int, default=None, metavar="INDEX", help="rerun one case and print it")
    args = ap.parse_args(argv)
    if args.only is not None:
        rng = random.Random(f"{args.seed}:{args.only}")
        print("case", args.only, "dict" if rng.random() < 0.7 else "file")
        report = run(1, args.seed, args.slots, start=args.only)
        for index, out in report.failures:
            print(index, out.kind, out.label, out.detail, sep="\n")
        print(dict(report.counts))
        return 0 if report.ok else 1
    report = run(
        args.cases,
        args.seed,
        args.slots,
        progress=lambda i: print(f"  {i + 1} cases", file=sys.stderr) if (i + 1) % 1000 == 0 else None,
    )
    c = report.counts
    print(f"cases: {args.cases} (seed {args.seed}, {args.slots} slots simulated per accepted case)")
    print(f"valid: {c['valid']}")
    print(f"clean errors (ScenarioError): {c['error']}")
    print(f"crashes: {c['crash']}")
    print(f"non-finite unflagged: {c['nonfinite']}")
    print(f"cases with a RuntimeWarning: {report.warned}")
    for index, out in report.failures[:20]:
        print(f"--- case {index} ({out.kind}): {out.label}\n{out.detail}")
    return 0 if report.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
