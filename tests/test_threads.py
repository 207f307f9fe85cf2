"""Threads that behave (etc_marl.core.threads): the serial kernel for small batches without numba's threading
layer, a thread count the user sets, torch's count left alone. numba's threading layer and torch's thread count
are process-global, so each check runs in a fresh interpreter."""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import etc_marl
from etc_marl import BatchSimulator
from etc_marl.core import threads

ROOT = str(Path(etc_marl.__file__).resolve().parents[1])
#: torch is in the rl extra: without it the probes check numba's side only, and report torch as None
HAVE_TORCH = importlib.util.find_spec("torch") is not None
TORCH1 = 1 if HAVE_TORCH else None  # torch's thread count the probes expect: the one they set

# the probe: torch set to one thread (and asked, which initialises its OpenMP state) before etc_marl is imported
PRELUDE = """
import json, sys
try:
    import torch
except ImportError:  # the rl extra is not installed
    torch = None
if torch is not None:
    torch.set_num_threads(1)
    assert torch.get_num_threads() == 1
from numba.np.ufunc import parallel as numba_parallel
import numpy as np
import etc_marl
from etc_marl import BatchSimulator
def report(**kw):
    kw.update(torch=None if torch is None else torch.get_num_threads(), layer=bool(numba_parallel._is_initialized))
    print(json.dumps(kw))
"""


def _run(code: str, **env: str) -> dict:
    e = dict(os.environ)
    e.pop(threads.ENV_VAR, None)
    e.update(PYTHONPATH=ROOT + os.pathsep + e.get("PYTHONPATH", ""), NUMBA_NUM_THREADS="2", **env)
    done = subprocess.run(
        [sys.executable, "-c", PRELUDE + code], env=e, capture_output=True, text=True, check=False, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_single_env_steps_without_numba_threads_and_leaves_torch_alone():
    r = _run(
        """
from etc_marl.envs import formation_v0
env = formation_v0.parallel_env()
env.reset(seed=0)
for _ in range(5):
    env.step({a: env.action_space(a).sample() for a in env.agents})
report()
"""
    )
    assert r == {"torch": TORCH1, "layer": False}


def test_a_small_batch_runs_serially_without_numba_threads():
    # B = 64 (e.g. SB3's vector env of 64 episodes): the old default ran the threaded kernel from B = 8 on
    assert 64 < threads.THREADED_MIN_B <= 1024
    r = _run(
        """
sim = BatchSimulator("di-formation", 64)
sim.reset(seed=0)
for _ in range(3):
    sim.step(sim.trigger())
from etc_marl.core.observation import local_observations
local_observations(sim)
report(parallel=sim.parallel)
"""
    )
    assert r == {"parallel": False, "torch": TORCH1, "layer": False}


@pytest.mark.skipif(not HAVE_TORCH, reason="torch's thread count needs torch (the rl extra)")
def test_the_threaded_kernel_leaves_torchs_thread_count_alone():
    r = _run(
        """
sim = BatchSimulator("di-formation", 1024)
sim.reset(seed=0)
sim.step(sim.trigger())
from etc_marl.core.observation import local_observations
local_observations(sim)
report(parallel=sim.parallel)
"""
    )
    assert r == {"parallel": True, "torch": TORCH1, "layer": True}


@pytest.mark.parametrize("how", ["call", "env"])
def test_one_thread_means_the_serial_kernel_whatever_b(how):
    call = "etc_marl.set_num_threads(1)\n" if how == "call" else ""
    env = {threads.ENV_VAR: "1"} if how == "env" else {}
    r = _run(
        call
        + """
sim = BatchSimulator("di-formation", 2048)
sim.reset(seed=0)
sim.step(sim.trigger())
report(parallel=sim.parallel, n=etc_marl.get_num_threads())
""",
        **env,
    )
    assert r == {"parallel": False, "n": 1, "torch": TORCH1, "layer": False}


def test_set_num_threads_is_honoured_for_the_call_and_numbas_own_count_restored():
    r = _run(
        """
import numba
from etc_marl.core import threads
seen = []
probe = lambda: seen.append(numba.get_num_threads())
threads.run_threaded(probe)  # default: numba's maximum (NUMBA_NUM_THREADS = 2)
etc_marl.set_num_threads(1)
threads.run_threaded(probe)
etc_marl.set_num_threads(None)
threads.run_threaded(probe)
report(seen=seen, after=numba.get_num_threads())
"""
    )
    assert r == {"seen": [2, 1, 2], "after": 2, "torch": TORCH1, "layer": True}


def test_the_environment_variable_sets_the_count():
    r = _run("report(n=etc_marl.get_num_threads())\n", **{threads.ENV_VAR: "1"})
    assert r["n"] == 1


@pytest.mark.parametrize("bad", [0, -1, 3, 2.0, "2", True])
def test_bad_thread_counts_are_errors_naming_the_argument(bad, monkeypatch):
    monkeypatch.setattr(threads.config, "NUMBA_NUM_THREADS", 2)
    with pytest.raises(ValueError, match=r"num_threads: got .*expected an integer from 1 to 2"):
        etc_marl.set_num_threads(bad)


@pytest.mark.parametrize("raw", ["zero", "0", "1.5", "99999"])
def test_a_bad_environment_variable_is_an_error_naming_it(raw, monkeypatch):
    monkeypatch.setattr(threads, "_count", None)
    monkeypatch.setenv(threads.ENV_VAR, raw)
    with pytest.raises(ValueError, match=rf"{threads.ENV_VAR}: got "):
        threads.get_num_threads()


def test_threaded_with_one_thread_equals_serial_bit_for_bit(monkeypatch):
    monkeypatch.setattr(threads, "_count", None)
    runs = []
    for parallel, count in ((False, None), (True, 1), (True, None)):
        threads.set_num_threads(count)
        sim = BatchSimulator("di-formation", 16, parallel=parallel)
        sim.reset(seed=3)
        for _ in range(20):
            sim.step(sim.trigger())
        runs.append((sim.X.copy(), sim.messages.copy()))
    threads.set_num_threads(None)
    for X, m in runs[1:]:
        assert np.array_equal(X, runs[0][0]) and np.array_equal(m, runs[0][1])


def test_one_compiled_signature_for_every_batch_size_and_model():
    # a fresh install compiles each specialisation (≈ 15 s for slot_serial): B = 1 used to pass a read-only
    # reference-parameter array (a broadcast view), a second type
    r = _run(
        """
from etc_marl.core import kernels as kn
from etc_marl.core.reference import reference_rows
from etc_marl.envs import formation_v0
for name, B in (("di-formation", 1), ("di-formation", 3), ("ss-formation", 1), ("di-tracking", 2)):
    sim = BatchSimulator(name, B)
    sim.reset(seed=0)
    sim.step(sim.trigger())
env = formation_v0.parallel_env()
env.reset(seed=0)
kernels = (kn.slot_serial_di, kn.slot_serial_ss, kn.slot_serial)
report(signatures=[len(k.signatures) for k in kernels], writeable=bool(reference_rows(None, 1)[1].flags.writeable))
"""
    )
    # each model's own entry point (D58) compiled once, the generic one not at all
    assert r["signatures"] == [1, 1, 0] and r["writeable"]
