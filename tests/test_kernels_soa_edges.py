"""The per-edge estimates' slot with the episodes innermost (kernels_soa.slot_serial_edges / slot_parallel_edges,
D60) against the present per-edge kernel (kernels.slot_serial_edges_di / slot_parallel_edges_di), bit for bit,
through BatchSimulator: two simulators of the same batch, seed and channel, one whose per-edge SoA slot is switched
off; after every slot every state, output, per-edge and channel array must hold the same bits. A counter on the
per-edge SoA entry point checks that it ran (a silent fall-back would compare the present kernel with itself).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _kernel_compare import ARRAYS, EDGE_ARRAYS, CountedRuns, assert_same, bits, random_decisions, theorem1

from etc_marl import BatchSimulator, preset
from etc_marl.core import kernels_soa as soa


def _pair(scenario, B=None, *, parallel=False, bound=None, seed=7, per_edge=None):
    kw = {"parallel": parallel, "per_edge": per_edge}
    if bound is not None:
        kw["bound"] = bound
    ref = BatchSimulator(scenario, B, **kw)
    fast = BatchSimulator(scenario, B, **kw)
    assert fast._soa_edges is not None
    ref._soa = ref._soa_edges = None  # the present kernels only
    fast._soa_edges = CountedRuns(fast._soa_edges)
    ref.reset(seed=seed)
    fast.reset(seed=seed)
    assert ref.per_edge and fast.per_edge
    assert_same(ref, fast, "reset", EDGE_ARRAYS)
    return ref, fast


def _run(ref, fast, decide, slots):
    k = 0
    while not ref.done and k < slots:
        bc = decide(ref, k)
        ref.step(bc)
        fast.step(bc)
        assert_same(ref, fast, f"slot {k}", EDGE_ARRAYS)
        k += 1
    return k


CHANNELS = {
    "perfect": None,  # per_edge=True over the perfect channel: every edge holds its sender's self-estimate
    "bernoulli": {"kind": "bernoulli", "p_loss": 0.3},
    "delay": {"kind": "bernoulli", "p_loss": 0.1, "delay": 2},
    "gilbert-ack": {"kind": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3, "loss_good": 0.0, "loss_bad": 0.8,
                    "ack": True},
}  # fmt: skip


def _scenario(name, estimator, channel):
    sc = dataclasses.replace(preset(name), estimator=estimator)
    return sc if channel is None else sc.replace(channel=channel)


@pytest.mark.parametrize("channel", list(CHANNELS))
@pytest.mark.parametrize("estimator", ["accurate", "constant"])
def test_serial_against_the_present_per_edge_kernel(channel, estimator):
    # one full chunk and a chunk of 6: the padding lanes must never leak into the episodes or their edges
    ref, fast = _pair(_scenario("di-formation", estimator, CHANNELS[channel]), soa.LANES + 6, per_edge=True)
    n = _run(ref, fast, theorem1, 150)
    assert fast._soa_edges.ran == n + 1 and n == 150
    if channel != "perfect":  # the channel made some edges differ from their sender's self-estimate
        senders = ref.graphs.nbr_idx[:, : ref.graphs.nbr_ptr[0, -1]]
        self_est = np.take_along_axis(ref.X, senders[:, :, None], axis=1)
        assert not np.array_equal(ref._XE[:, : senders.shape[1]], self_est)


def test_tracking_random_broadcasts_delayed_threaded():
    sc = _scenario("di-tracking", "accurate", CHANNELS["delay"])
    ref, fast = _pair(sc, 40, parallel=True, per_edge=True)
    n = _run(ref, fast, random_decisions(1), 120)
    assert fast._soa_edges.ran == n + 1 and ref.eps0.max() > 0.0


def test_threaded_bernoulli_with_ack():
    sc = _scenario("di-formation", "accurate", {"kind": "bernoulli", "p_loss": 0.3, "ack": True})
    ref, fast = _pair(sc, 2 * soa.LANES + 5, parallel=True)
    n = _run(ref, fast, random_decisions(4), 100)
    assert fast._soa_edges.ran == n + 1
    assert 0.0 < ref._ch_acked.mean() < 1.0


def test_divergent_episode_over_a_lossy_channel():
    # a few episodes pushed out of a low bound: the slot where one leaves it runs on the SoA path (restored lane by
    # lane with its edges, its outputs at t₀), the following ones on the present per-edge kernel
    base = _scenario("di-formation", "accurate", CHANNELS["bernoulli"])
    missions = [
        dataclasses.replace(base, perturbation=dataclasses.replace(base.perturbation, dmax=300.0 * (1 + b)))
        if b % 4 == 1
        else base
        for b in range(34)
    ]
    ref, fast = _pair(missions, bound=60.0, seed=11)
    diverged_at = None
    k = 0
    while not ref.done and k < 200:
        bc = ref.trigger()
        ran = fast._soa_edges.ran
        ref.step(bc)
        fast.step(bc)
        assert_same(ref, fast, f"slot {k}", EDGE_ARRAYS)
        if diverged_at is None and ref.diverged.any():
            diverged_at = k
            assert fast._soa_edges.ran == ran + 1
        k += 1
    assert diverged_at is not None and fast._soa_edges.ran == diverged_at + 2 and diverged_at + 1 < k
    assert 1 < ref.diverged.sum() < ref.B


def test_per_edge_soa_over_a_perfect_channel_is_the_shared_soa_slot():
    # per_edge=True over the perfect channel: the per-edge SoA slot gives the shared SoA slot's numbers
    sc = _scenario("di-tracking", "accurate", None)
    shared = BatchSimulator(sc, 70, parallel=False)
    edges = BatchSimulator(sc, 70, parallel=False, per_edge=True)
    edges._soa_edges = CountedRuns(edges._soa_edges)
    shared.reset(seed=3)
    edges.reset(seed=3)
    for _ in range(60):
        bc = shared.trigger()
        shared.step(bc)
        edges.step(bc)
        for name in ARRAYS:
            assert np.array_equal(bits(getattr(shared, name)), bits(getattr(edges, name))), name
    assert edges._soa_edges.ran == 61
