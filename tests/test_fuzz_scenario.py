"""Fuzzing the scenario inputs (examples/fuzz_inputs.py's harness, a bounded number of seeded cases): every
mutated dict or file is answered with a Scenario or a ScenarioError, and an accepted scenario simulates a few
slots with finite P and Theorem 1's sides (or flags divergence). docs/ROBUSTNESS.md has the 10 000-case run."""

import importlib.util
import random
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parent.parent / "examples" / "fuzz_inputs.py"


@pytest.fixture(scope="module")
def fuzz():
    spec = importlib.util.spec_from_file_location("fuzz_inputs", _PATH)
    module = importlib.util.module_from_spec(spec)
    sys.modules["fuzz_inputs"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


def _failures(report):
    return "\n".join(f"case {i} ({o.kind}): {o.label}\n{o.detail}" for i, o in report.failures[:5])


@pytest.mark.parametrize("seed", [0, 1])
def test_mutated_inputs_answered_cleanly(fuzz, seed):
    report = fuzz.run(300, seed=seed)
    assert report.ok, _failures(report)
    c = report.counts
    assert sum(c.values()) == 300
    # the harness exercises both branches: refusals, and accepted scenarios that were simulated
    assert c["error"] >= 100
    assert c["valid"] >= 30


def test_harness_is_reproducible(fuzz, tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = [(o.kind, o.label) for o in (fuzz.run_case(7, i, tmp_path / "a") for i in range(60))]
    b = [(o.kind, o.label) for o in (fuzz.run_case(7, i, tmp_path / "b") for i in range(60))]
    assert a == b
    assert len({label for _, label in a}) > 30  # and the cases differ from one another


def test_harness_detects_crashes_and_unflagged_non_finite_numbers(fuzz, monkeypatch, tmp_path):
    """The two failure checks can fail: a non-ScenarioError, and an infinite side without the diverged flag."""
    import numpy as np

    class Evil(dict):  # a dict whose iteration fails: from_dict cannot turn that into a ScenarioError
        def __iter__(self):
            raise TypeError("unhashable type: 'list'")

    monkeypatch.setattr(fuzz, "dict_case", lambda rng: (Evil(model="DI"), "evil dict"))
    report = fuzz.run(20, seed=0)
    assert report.counts["crash"] > 0 and not report.ok
    assert all(o.label == "evil dict" and "TypeError" in o.detail for _, o in report.failures)
    monkeypatch.undo()

    real = fuzz.BatchSimulator

    class InfiniteSides(real):
        def reset(self, *args, **kwargs):
            out = super().reset(*args, **kwargs)
            self.sides[...] = np.inf
            return out

    monkeypatch.setattr(fuzz, "BatchSimulator", InfiniteSides)
    report = fuzz.run(40, seed=0)
    assert report.counts["nonfinite"] == report.counts["valid"] + report.counts["nonfinite"] > 0
    assert not report.ok


def test_file_cases_cover_each_kind(fuzz, tmp_path):
    labels = set()
    for i in range(400):
        rng = random.Random(f"3:{i}")
        _, label = fuzz.file_case(rng, tmp_path, i)
        labels.add(label.split()[1] if label.startswith("file") else "spec")
    for kind in fuzz.FILE_KINDS:
        assert any(lab.startswith(kind) for lab in labels), (kind, labels)
