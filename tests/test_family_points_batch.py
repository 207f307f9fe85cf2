"""The points of a family comparison in one simulator (D65): each policy's records are those of its own
simulator, the grouped backend gives every task run_local's columns, and what may not share a simulator runs
alone."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from test_family_compare import _scalars, small_family_spec

from etc_marl.analysis.batches import run_local
from etc_marl.analysis.family_compare import (
    draw_seeds,
    draws_columns,
    groupable,
    run_draws,
    run_grouped,
    run_points_draws,
)
from etc_marl.baselines import (
    AnalyticTrigger,
    BasePolicy,
    DynamicTrigger,
    Never,
    Periodic,
    RandomRate,
    RelativeThreshold,
    StaticThreshold,
)
from etc_marl.baselines.teacher import LookaheadTeacher
from etc_marl.scenario.family import Family


class _EtaScale(BasePolicy):
    """An η-mode policy: the scenario's η times ``scale`` for every agent."""

    name = "eta-scale"
    action_mode = "eta"

    def __init__(self, scale: float):
        super().__init__()
        self.scale = scale

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.full(obs.shape[:-1], self.scenario.trigger.eta * self.scale)


def _draws(n: int = 8):
    seeds = draw_seeds(n)
    return Family(small_family_spec()).draws(seeds), seeds


BROADCAST = [
    lambda: AnalyticTrigger(5.0),
    lambda: AnalyticTrigger(0.5),
    lambda: DynamicTrigger(0.1),
    lambda: Periodic(3),
    lambda: StaticThreshold(0.05),
    lambda: RelativeThreshold(0.3),
    Never,
]


def test_points_in_one_simulator_give_each_points_own_records():
    scs, seeds = _draws()
    together = run_points_draws([make() for make in BROADCAST], scs, seeds)
    alone = [run_draws(make(), scs, seeds) for make in BROADCAST]
    assert [[_scalars(r) for r in rs] for rs in together] == [[_scalars(r) for r in rs] for rs in alone]
    # the points differ, so a row taken from another point's episodes would show
    assert len({tuple(r.messages for r in rs) for rs in alone}) >= 5


def test_eta_points_in_one_simulator():
    scs, seeds = _draws(5)
    makes = [lambda: _EtaScale(0.5), lambda: _EtaScale(2.0), lambda: _EtaScale(8.0)]
    together = run_points_draws([m() for m in makes], scs, seeds)
    alone = [run_draws(m(), scs, seeds) for m in makes]
    assert [[_scalars(r) for r in rs] for rs in together] == [[_scalars(r) for r in rs] for rs in alone]
    with pytest.raises(ValueError, match="one action mode"):
        run_points_draws([_EtaScale(1.0), Periodic(2)], scs, seeds)


def test_what_may_not_share_a_simulator():
    assert groupable(Periodic(2)) and groupable(AnalyticTrigger(1.0))
    assert not groupable(RandomRate(0.2))  # its stream follows its rows
    assert not groupable(LookaheadTeacher(0.01, 5, "never"))  # privileged: reads the whole simulator
    scs, seeds = _draws(2)
    with pytest.raises(ValueError, match="groupable"):
        run_points_draws([Periodic(2), RandomRate(0.2)], scs, seeds)


def test_grouped_backend_gives_run_locals_columns():
    from etc_marl.analysis.batches import BatchTask

    scs, seeds = _draws(6)
    makes = [*BROADCAST[:4], lambda: RandomRate(0.3), lambda: _EtaScale(2.0), lambda: _EtaScale(0.5)]

    def tasks():
        return [
            BatchTask(f"k{i}", "f", "f", {}, f"p{i}", make(), 0, scs, seeds, job=draws_columns)
            for i, make in enumerate(makes)
        ]

    def collect(runner):
        got = {}
        runner(tasks(), lambda t, cols: got.__setitem__(t.key, cols))
        return got

    local = collect(run_local)
    # one thread; two threads (D73) with the default groups and with groups of two (five units at once)
    for runner in (
        functools.partial(run_grouped, workers=1),
        functools.partial(run_grouped, workers=2),
        functools.partial(run_grouped, workers=2, group=2),
    ):
        grouped = collect(runner)
        assert sorted(grouped) == sorted(local)
        for k in local:
            a, b = grouped[k], local[k]
            assert a.keys() == b.keys()
            for c in a:
                np.testing.assert_array_equal(
                    np.asarray(a[c], dtype=object), np.asarray(b[c], dtype=object), err_msg=f"{runner}: {c}"
                )


class _Counts(BasePolicy):
    """Never broadcasts; counts its calls (slots asked) in ``calls``, shared by every copy."""

    name = "counts"
    calls = [0]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        _Counts.calls[0] += 1
        return np.zeros(obs.shape[:-1], dtype=bool)


def test_grouped_backend_on_threads_stops_the_other_units_on_an_error():
    from etc_marl.analysis.batches import BatchTask
    from etc_marl.analysis.family_compare import Cancelled

    scs, seeds = _draws(3)
    slots = max(sc.num_slots for sc in scs)
    # a failing unit alone (a policy of its own mode: a unit of its own) beside a group of 1 000 000 slots' worth of
    # points that would run for minutes: the error comes out, and the others stop within a few slots of it
    failing = BatchTask("bad", "f", "f", {}, "bad", _EtaFails(3), 0, scs, seeds, job=draws_columns)
    _Counts.calls[0] = 0
    long = [
        BatchTask(f"c{i}", "f", "f", {}, f"c{i}", _Counts(), 0, scs * 40, list(seeds) * 40, job=draws_columns)
        for i in range(2)
    ]
    got = []
    with pytest.raises(RuntimeError, match="on purpose"):
        run_grouped([failing, *long], lambda t, cols: got.append(t.key), workers=2)
    assert got == []
    assert _Counts.calls[0] < slots  # the long unit stopped at a slot soon after the error (D73)
    with pytest.raises(ValueError, match="workers: got 0, expected a positive number of threads"):
        run_grouped([failing], lambda t, cols: None, workers=0)
    assert issubclass(Cancelled, Exception)


class _EtaFails(_EtaScale):
    """An η-mode policy that raises at its ``at``-th call."""

    def __init__(self, at: int):
        super().__init__(1.0)
        self.at, self.calls = at, 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        if self.calls == self.at:
            raise RuntimeError("policy failed on purpose")
        return super().__call__(obs)


def test_the_serial_kernels_release_the_gil_for_run_groupeds_threads():
    """D73: two units' kernels run at once only if the serial entry points, the observation fill and the
    perturbation draws are compiled without the GIL; the threaded ones start numba's own threads instead."""
    from etc_marl.core import disturbances, observation
    from etc_marl.core import kernels as kn
    from etc_marl.core import kernels_soa as soa

    serial = [kn.slot_serial, kn.slot_serial_di, kn.slot_serial_ss, kn.slot_serial_edges_di, kn.observe_di]
    serial += [soa.slot_serial, soa.slot_serial_edges, observation._fill, observation._fill_history, disturbances.fill]
    for f in serial:
        assert f.targetoptions.get("nogil") is True, f.py_func.__name__
    for f in (kn.slot_parallel_di, soa.slot_parallel):
        assert not f.targetoptions.get("nogil"), f.py_func.__name__


def test_grouped_units_on_threads_never_enter_numbas_threads(monkeypatch):
    """D73: a unit's simulators are serial and so is their observation fill, however large the batch; two
    Python threads entering a threaded numba function at once is what the workqueue layer aborts on."""
    from etc_marl.analysis.batches import BatchTask
    from etc_marl.core import threads

    def refuse(*args, **kwargs):
        raise AssertionError("a threaded numba function was entered from a run_grouped unit")

    monkeypatch.setattr(threads, "THREADED_MIN_B", 2)  # every batch here would otherwise fill on numba's threads
    monkeypatch.setattr(threads, "run_threaded", refuse)
    scs, seeds = _draws(4)
    makes = [lambda: Periodic(2), lambda: Periodic(3), lambda: StaticThreshold(0.05), lambda: RandomRate(0.2)]
    tasks = [
        BatchTask(f"k{i}", "f", "f", {}, f"p{i}", make(), 0, scs, seeds, job=draws_columns)
        for i, make in enumerate(makes)
    ]
    got = {}
    run_grouped(tasks, lambda t, cols: got.__setitem__(t.key, cols), workers=2)
    assert sorted(got) == [f"k{i}" for i in range(4)]
    # the same switch, seen directly: a serial simulator's fill is serial, a threaded one's threaded
    from etc_marl import BatchSimulator
    from etc_marl.core.observation import threaded_fill

    assert not threaded_fill(BatchSimulator(scs[0], 4, parallel=False))
    assert threaded_fill(BatchSimulator(scs[0], 4, parallel=True))
