"""Per-edge estimates computed once per distinct start (etc_marl.core.edges.deliver): which edges read their
sender's self-estimate (SELF), which compute their own, and that the sorting never changes a result."""

import numpy as np
import pytest

from etc_marl import BatchSimulator, preset
from etc_marl.core.edges import SELF


def _canon(sim, b=0):
    """(the slot's canon rows of episode b's edges, the count of computed ones) after a serial slot of episode b."""
    M = int(sim.graphs.nbr_ptr[b, -1])
    canon = sim._scratch.edge_canon[0]
    return canon[:M].copy(), int(canon[-1])


def _step_one(sim, rng, p_extra=0.3):
    bc = sim.trigger() | (rng.random((sim.B, sim.N)) < p_extra)
    sim.step(bc)


@pytest.mark.parametrize("name", ["di-formation", "ss-formation"])
def test_over_a_perfect_channel_every_edge_reads_its_senders_self_estimate(name):
    sim = BatchSimulator(preset(name).replace(**{"perturbation.dmax": 2.0}), 1, per_edge=True, parallel=False)
    sim.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        _step_one(sim, rng)
        rows, computed = _canon(sim)
        assert computed == 0 and np.all(rows == SELF)  # the slot's arithmetic is the shared path's


def test_a_delayed_message_makes_the_edges_of_its_sender_share_one_computed_estimate():
    sc = preset("di-formation").replace(estimator="accurate", channel={"delay": 2})
    sim = BatchSimulator(sc, 1, parallel=False)
    sim.reset(seed=3)
    rng = np.random.default_rng(1)
    seen = False
    for _ in range(40):
        _step_one(sim, rng)
        rows, computed = _canon(sim)
        senders = sim.graphs.nbr_idx[0, : rows.size]
        own = np.flatnonzero(rows == np.arange(rows.size))
        assert computed == own.size
        # at most one computed estimate per sender here (all its neighbours take its messages at the same slot)
        assert np.unique(senders[own]).size == own.size
        for e in np.flatnonzero(rows >= 0):  # a non-SELF edge reads a computed edge of the same sender
            assert rows[rows[e]] == rows[e] and senders[rows[e]] == senders[e] and rows[e] <= e
        seen = seen or computed > 0
    assert seen  # a delayed message leaves its receivers' estimates apart from the sender's own


@pytest.mark.parametrize(
    "channel",
    [{"kind": "bernoulli", "p_loss": 0.3}, {"delay": 1, "delay_probs": [0.5, 0.5]}],
)
def test_an_episode_is_the_same_alone_and_among_episodes_sorted_differently(channel):
    # the thread's canon rows are rewritten for every episode: an episode among others (perfect, lossy, delayed)
    # gives the numbers it gives alone, bit for bit
    base = preset("di-formation").replace(estimator="accurate", **{"perturbation.dmax": 3.0})
    mine = base.replace(channel=channel)
    others = [base, base.replace(channel={"delay": 2}), base.replace(channel={"kind": "bernoulli", "p_loss": 0.6})]
    mixed = BatchSimulator([others[0], mine, others[1], others[2]], parallel=False)
    alone = BatchSimulator(mine, 1, parallel=False)
    mixed.reset(seed=[4, 9, 5, 6])
    alone.reset(seed=9)
    rng = np.random.default_rng(2)
    while not alone.done:
        bc = mixed.trigger() | (rng.random((4, mixed.N)) < 0.2)
        mixed.step(bc, active=~mixed.episode_done)
        alone.step(bc[1:2])
        np.testing.assert_array_equal(mixed.X[1], alone.X[0])
        np.testing.assert_array_equal(mixed.edge_estimates[1], alone.edge_estimates[0])
        np.testing.assert_array_equal(mixed.sides[1], alone.sides[0])
