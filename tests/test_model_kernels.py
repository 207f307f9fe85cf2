"""Each model's own kernels (kernels.slot_serial_di …, slot_serial_ss …, issue 16, D58): the same bits as the
generic kernels, and a one-model process compiles none of the generic ones (so none of the other model's formulas)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from etc_marl import BatchSimulator, preset
from etc_marl.core import kernels as kn
from etc_marl.models import DI, SS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_for_model_picks_each_models_own_kernels():
    for generic in (kn.slot_serial, kn.slot_parallel, kn.observe, kn.slot_serial_edges, kn.observe_edges):
        di, ss = kn.for_model(generic, DI), kn.for_model(generic, SS)
        assert len({generic, di, ss}) == 3
        assert di.__name__ == generic.__name__ + "_di" and ss.__name__ == generic.__name__ + "_ss"
    assert BatchSimulator("di-formation", 2)._kernel is kn.slot_serial_di
    assert BatchSimulator("ss-formation", 2)._kernel is kn.slot_serial_ss


def _run(sim: BatchSimulator, slots: int, seed: int) -> tuple[np.ndarray, ...]:
    sim.reset(seed=seed)
    for k in range(slots):
        bc = sim.trigger() if k % 3 else np.ones((sim.B, sim.N), dtype=bool)
        sim.step(bc)
    return sim.X.copy(), sim.sides.copy(), sim.messages.copy(), sim.P.copy()


@pytest.mark.parametrize(
    "name, extra",
    [
        ("di-formation", {"estimator": "accurate"}),
        ("di-tracking", {"gains.gamma": 0.1}),
        ("di-formation", {"channel": {"kind": "bernoulli", "p_loss": 0.3}}),
    ],
)
def test_the_di_kernels_give_the_generic_kernels_bits(name, extra):
    sc = preset(name).replace(**extra)
    special = BatchSimulator(sc, 3)
    generic = BatchSimulator(sc, 3)
    per_edge = generic.per_edge
    # the generic entry points, which branch on the model id at run time (what the DI ran before issue 16)
    generic._kernel = kn.slot_serial_edges if per_edge else kn.slot_serial
    assert special._kernel is (kn.slot_serial_edges_di if per_edge else kn.slot_serial_di)
    a = _run(special, 40, 5)
    b = _run(generic, 40, 5)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert a[2].sum() > 0


@pytest.mark.parametrize("model", ["di", "ss"])
def test_a_one_model_process_compiles_no_generic_kernel(model):
    code = f"""
import json
from etc_marl import BatchSimulator
from etc_marl.core import kernels as kn
for name, B in (("{model}-formation", 1), ("{model}-tracking", 3)):
    sim = BatchSimulator(name, B)
    sim.reset(seed=0)
    sim.step(sim.trigger())
    sim.observe_now()
kernels = (kn.slot_serial, kn.observe, kn.slot_serial_di, kn.observe_di, kn.slot_serial_ss, kn.observe_ss)
print(json.dumps({{k.__name__: len(k.signatures) for k in kernels}}))
"""
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    other = "ss" if model == "di" else "di"
    assert got == {
        "slot_serial": 0, "observe": 0,
        f"slot_serial_{model}": 1, f"observe_{model}": 1,
        f"slot_serial_{other}": 0, f"observe_{other}": 0,
    }  # fmt: skip
