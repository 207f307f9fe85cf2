"""The points of a family comparison in one simulator (D65): each policy's records are those of its own
simulator, the grouped backend gives every task run_local's columns, and what may not share a simulator runs
alone."""

from __future__ import annotations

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

    grouped, local = collect(run_grouped), collect(run_local)
    assert sorted(grouped) == sorted(local)
    for k in local:
        a, b = grouped[k], local[k]
        assert a.keys() == b.keys()
        for c in a:
            np.testing.assert_array_equal(np.asarray(a[c], dtype=object), np.asarray(b[c], dtype=object), err_msg=c)
