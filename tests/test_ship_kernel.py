"""The surface ship's own compiled slot (D58, kernels.slot_serial_ss: the model id a compile-time literal, n = 3 and
p = 16 constants). Against the generic slot (``kernels.slot_serial``: the model a run-time value inside every
formula, what the ship ran before), bit for bit after every slot,
through BatchSimulator: both estimators, tracking with adaptation and projection, body-frame perturbations,
batches that are not a multiple of the SoA chunk (64), random decisions and Theorem 1's, and diverging episodes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _kernel_compare import assert_same, bits, random_decisions, theorem1

from etc_marl import BatchSimulator, preset
from etc_marl.core import kernels as kn


class _Counted:
    """Counts the calls of a kernel entry point (so a test cannot compare a kernel with itself unnoticed)."""

    def __init__(self, fn):
        self.fn, self.calls = fn, 0

    def __call__(self, *args):
        self.calls += 1
        return self.fn(*args)


def _pair(scenario, B=None, *, bound=None, seed=3):
    kw = {"parallel": False} if bound is None else {"parallel": False, "bound": bound}
    old = BatchSimulator(scenario, B, **kw)
    new = BatchSimulator(scenario, B, **kw)
    assert new._kernel is kn.slot_serial_ss  # what the simulator runs for the ship
    old._kernel = _Counted(kn.slot_serial)  # not a dispatcher: never bound, every slot counted
    old.reset(seed=seed)
    new.reset(seed=seed)
    assert_same(old, new, "reset")
    return old, new


def _run(old, new, slots, decide):
    for k in range(slots):
        if old.done:
            break
        bc = decide(old, k)
        old.step(bc)
        new.step(bc)
        assert_same(old, new, f"slot {k}")
    return k


@pytest.mark.parametrize("estimator", ["accurate", "constant"])
def test_formation_both_estimators(estimator):
    old, new = _pair(preset("ss-formation").replace(estimator=estimator), 67)  # 67: not a multiple of 64
    k = _run(old, new, 60, theorem1)
    assert old._kernel.calls == k + 2  # reset's slot 0 and every step ran the old slot
    assert new.messages.sum() > new.B * new.N  # Theorem 1 made agents send after t = 0


def test_tracking_with_adaptation_projection_and_random_decisions():
    sc = preset("ss-tracking").replace(**{"gains.gamma": 0.5, "gains.projection": True, "estimator": "accurate"})
    old, new = _pair(sc, 5)
    _run(old, new, 80, random_decisions(1))
    theta_bar = new.X[..., new._cols.theta_bar]
    assert np.ptp(theta_bar - theta_bar[:, :, :1]) > 0  # θ̄ adapted (γ > 0)


def test_body_frame_perturbations_and_mixed_missions():
    base = preset("ss-formation").replace(estimator="accurate")
    body = dataclasses.replace(base.perturbation, frame="body")
    missions = [dataclasses.replace(base, perturbation=dataclasses.replace(body, dmax=1.0 + b)) for b in range(3)]
    old, new = _pair(missions)
    _run(old, new, 50, theorem1)


def test_diverging_episodes():
    # large perturbations on some episodes push them out of a low bound at different slots: restored to their
    # state at the slot's start, flagged, and left still by both kernels alike
    base = preset("ss-formation").replace(estimator="accurate")
    missions = [
        dataclasses.replace(base, perturbation=dataclasses.replace(base.perturbation, dmax=4000.0 * (1 + b)))
        if b % 3 == 1
        else base
        for b in range(7)
    ]
    old, new = _pair(missions, bound=50.0, seed=11)
    _run(old, new, 40, theorem1)
    assert not new.diverged.any()  # the divergence comes later, in a slot of a running batch
    _run(old, new, 110, theorem1)
    assert 0 < new.diverged.sum() < new.B


def test_observe_gives_the_old_slots_observation():
    # observe (the ship's own, D58) recomputes at the clock's time what the old slot computed at its slot's end
    old, new = _pair(preset("ss-formation").replace(estimator="accurate"), 2)
    _run(old, new, 5, random_decisions(4))
    names = ("P", "eps0", "gbar", "sbar", "sides")
    for name in names:
        getattr(new, name)[:] = np.nan
    new.observe_now()
    for name in names:
        assert np.array_equal(bits(getattr(old, name)), bits(getattr(new, name))), name
