"""What a family comparison's first run compiles (D67) and its random points in one simulator (D68): the batches
too small to repay the SoA slot's compilation never try it, a helper process compiles the observation's entry
points with the slot's signatures (so the slot's compilation loads them), it stays out of the way when the
cache holds them, and random points grouped give each point's own records."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_family_compare import _scalars, small_family_spec

import etc_marl
from etc_marl.analysis import family_compare as fc
from etc_marl.analysis.batches import BatchTask, run_local
from etc_marl.baselines import Periodic, RandomRate
from etc_marl.core import kernels_soa as soa
from etc_marl.core import warmup
from etc_marl.core.simulator import BatchSimulator
from etc_marl.scenario import preset
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family


def _gusty_draws(n: int):
    """Draws of a small family whose perturbation laws differ from draw to draw (gusts of drawn durations): the
    random points' batches (before D36, one per law) then differ from the other points'."""
    d = family("di-gusts").to_dict()
    small = small_family_spec()
    d.update(T=small["T"], formation=small["formation"], name="small-gusts")
    seeds = fc.draw_seeds(n)
    return Family(d).draws(seeds), seeds


class _Recorded(BatchSimulator):
    """A BatchSimulator that remembers every instance (batch size, whether it may try the SoA slot)."""

    made: list[tuple[int, bool]] = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        _Recorded.made.append((self.B, self._soa is not None))


@pytest.fixture
def recorded(monkeypatch):
    _Recorded.made = []
    monkeypatch.setattr(fc, "BatchSimulator", _Recorded)
    return _Recorded.made


def test_random_points_in_one_simulator_give_each_points_own_records(recorded):
    scs, seeds = _gusty_draws(5)
    rates = [0.05, 0.2, 0.5]
    together = fc.run_random_points_draws([RandomRate(p) for p in rates], scs, seeds)
    n_together = len(recorded)
    alone = [fc.run_draws(RandomRate(p), scs, seeds) for p in rates]
    assert [[_scalars(r) for r in rs] for rs in together] == [[_scalars(r) for r in rs] for rs in alone]
    assert len({tuple(r.messages for r in rs) for rs in alone}) == 3  # the points differ
    # one simulator per batch of before D36 for the three points, as each point alone has
    batches = fc.batches(scs, "auto", by_law=True)
    assert len(batches) > len(fc.batches(scs, "auto")) and n_together == len(batches)
    with pytest.raises(ValueError, match="random points"):
        fc.run_random_points_draws([RandomRate(0.1), Periodic(2)], scs, seeds)


def test_grouped_backend_runs_random_points_together_with_run_locals_columns(recorded):
    scs, seeds = _gusty_draws(4)
    makes = [lambda: RandomRate(0.1), lambda: RandomRate(0.3), lambda: Periodic(2), lambda: Periodic(4)]

    def tasks():
        return [
            BatchTask(f"k{i}", "f", "f", {}, f"p{i}", make(), 0, scs, seeds, job=fc.draws_columns)
            for i, make in enumerate(makes)
        ]

    got: dict[str, dict] = {}
    fc.run_grouped(tasks(), lambda t, cols: got.__setitem__(t.key, cols))
    n_grouped = len(recorded)
    ref: dict[str, dict] = {}
    run_local(tasks(), lambda t, cols: ref.__setitem__(t.key, cols))
    assert sorted(got) == sorted(ref)
    for k in ref:
        for c in ref[k]:
            np.testing.assert_array_equal(np.asarray(got[k][c], dtype=object), np.asarray(ref[k][c], dtype=object))
    # the two random points share each of their batches' simulators, the two periodic points theirs
    assert n_grouped == len(fc.batches(scs, "auto", by_law=True)) + len(fc.batches(scs, "auto"))


def test_a_family_comparisons_batches_do_not_try_the_soa_slot(recorded):
    scs, seeds = fc.as_family(small_family_spec()).draws(fc.draw_seeds(1)), fc.draw_seeds(1)
    J = soa.SOA_MIN_B + 8  # points × one draw: a DI batch of one graph and one clock, which would qualify
    fc.run_points_draws([Periodic(2 + j) for j in range(J)], scs, seeds)
    assert recorded == [(J, False)]
    assert not fc.soa_repays(64 * 5, 10, 600)  # the README's largest batch: 64 points × 5 draws of 10 agents
    assert fc.soa_repays(4096, 10, 2000)


def test_soa_slot_false_keeps_the_present_kernel_only():
    sc = preset("di-formation")
    assert BatchSimulator(sc, soa.SOA_MIN_B)._soa is not None
    off = BatchSimulator(sc, soa.SOA_MIN_B, soa_slot=False)
    assert off._soa is None and off._soa_edges is None


def test_no_helper_when_disabled_cached_or_unable_to_start(monkeypatch):
    sc = preset("di-formation")
    warmup.warm(sc)  # this process's cache now holds the observation's entry points
    assert all(warmup.cached(d) for d in warmup.observation_dispatchers())
    assert not warmup.wanted(sc)
    monkeypatch.setattr(warmup, "cached", lambda d: False)  # as on an empty cache
    assert warmup.wanted(sc)
    monkeypatch.setenv(warmup.ENV, "0")
    assert not warmup.wanted(sc)
    monkeypatch.delenv(warmup.ENV)
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    with warmup.compile_helper(sc) as started:
        assert not started  # could not start: the caller compiles as before


def test_the_helper_imports_this_package_not_a_source_tree_in_the_working_directory(tmp_path, monkeypatch):
    """The README's first command runs in a clone: `python -m` would put the clone's own ``etc_marl/`` first on the
    helper's path, and it would compile into a cache the installed package never reads (measured: no gain)."""
    decoy = tmp_path / "etc_marl"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("raise SystemExit('the decoy was imported')\n")
    monkeypatch.chdir(tmp_path)
    argv = warmup.helper_command()
    assert argv[-2:] == ["-m", "etc_marl.core.warmup"]
    probe = [*argv[:-2], "-c", "import etc_marl; print(etc_marl.__file__)"]
    out = subprocess.run(probe, env=warmup.helper_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).resolve() == Path(etc_marl.__file__).resolve()
    # and the plain `python -m` form would have imported the decoy (so this test can fail)
    plain = subprocess.run([sys.executable, "-c", "import etc_marl"], capture_output=True, text=True)
    assert plain.returncode != 0 and "decoy" in plain.stderr


def test_compile_helper_ends_a_helper_still_running_on_leaving(monkeypatch):
    sc = preset("di-formation")
    monkeypatch.setattr(warmup, "wanted", lambda sc: True)
    procs = []
    real = subprocess.Popen

    def popen(args, **kw):  # a helper that would outlive the block
        procs.append(real([sys.executable, "-c", "import sys, time; sys.stdin.read(); time.sleep(60)"], **kw))
        return procs[-1]

    monkeypatch.setattr(subprocess, "Popen", popen)
    with warmup.compile_helper(sc) as started:
        assert started
    assert procs[0].poll() is not None  # ended, not left behind


_COMPILED = """
import json, sys
from numba.core import event as ev
names = []
class L(ev.Listener):
    def on_start(self, e):
        names.append(e.data["dispatcher"].py_func.__name__)
    def on_end(self, e):
        pass
ev.register("numba:compile", L())
from etc_marl.core.observation import Observer
from etc_marl.core.simulator import BatchSimulator
from etc_marl.scenario import Scenario
sc = Scenario.from_dict(json.loads(sys.stdin.read()))
sim = BatchSimulator([sc] * 3)
sim.reset(seed=0)
Observer(sim, "symlog")()
sim.step(sim.trigger())
Observer(sim, "symlog")()
print(json.dumps(names))
"""


@pytest.mark.slow
def test_the_helper_compiles_what_the_slots_compilation_then_loads(tmp_path):
    """On an empty cache (NUMBA_CACHE_DIR): the helper's run, then a simulator's first slot and observation in a
    new process compile the slot but load the observation's entry points from what the helper wrote."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(etc_marl.__file__).parents[1]), env.get("PYTHONPATH", "")])
    draw = json.dumps(fc.as_family(small_family_spec()).draws(fc.draw_seeds(1))[0].to_dict())
    job = json.dumps({"scenario": json.loads(draw), "normalization": "symlog", "history": False})
    subprocess.run([sys.executable, "-m", "etc_marl.core.warmup"], input=job.encode(), env=env, check=True)
    out = subprocess.run(
        [sys.executable, "-c", _COMPILED], input=draw.encode(), env=env, check=True, capture_output=True
    )
    compiled = set(json.loads(out.stdout.decode().splitlines()[-1]))
    assert {"slot_serial_di", "_episode_slot", "_rhs", "fill"} <= compiled
    assert not compiled & {"_observe_episode", "_fill", "_fill_block", "symlog_f32", "fast_log1p", "observe_di"}
