"""Lossy and delayed channels (D37): which message reaches which neighbour, and when.

The paper assumes every message reaches every neighbour at once (arXiv 1709.06652, assumption A6). Here each
directed link (sender j → receiver i, one CSR entry e of the episode's graph, :mod:`etc_marl.core.formation`)
may lose a message or deliver it d slots late:

``perfect``          every message delivered (A6).
``bernoulli``        each delivery lost independently with probability p_loss.
``gilbert_elliott``  each link a two-state Markov chain (good → bad with probability p_gb per slot, bad → good
                     with p_bg), a delivery lost with probability loss_good or loss_bad in the state of the slot
                     it is sent in: losses in bursts (Gilbert 1960, Elliott 1963). The chain starts from its
                     stationary law and moves every slot, sent or not.
delay                a message sent at slot k is delivered at slot k + d, d the fixed ``delay`` or ``delay`` + k'
                     with k' drawn per message from ``delay_probs``; a link delivers in the order sent (a message
                     that would overtake an earlier one waits for it), and of several arriving in one slot the
                     newest resets the estimate.

The t = 0 broadcast (D8) initialises every estimate: it is always delivered at once (a receiver without an
estimate of its neighbour has no control law). A delivered message carries what its sender held when it sent
it (q_j, q̇_j, θ̄_j at the start of its slot): a late one resets the receiver's estimate to that stale content
(it is not propagated to the present; D37).

Every draw is counter-based (as the perturbations, D30: :func:`etc_marl.core.disturbances.uniform01` with
streams of its own) — a function of (the episode's seed, receiver, sender, slot) — so the same seed loses the
same messages whatever the policy sends, whatever the batch, and a prefix of an episode never depends on what
comes after it. :func:`route` runs outside the simulator's compiled slot, before it, and fills the slot's
deliveries (``arrive`` [B, M], ``content`` [B, M, 2n + p]) that the slot applies to the per-edge estimates.

Acknowledgements (D40): ``acked[B, N]`` is, for each sender, the fraction of its neighbours that hold its latest
message, as known after the slot's deliveries — what the sender learns one slot later, at its next decision.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from etc_marl.core.disturbances import uniform01

__all__ = ["KINDS", "NONE", "ChannelLaw", "ChannelState", "empty_state", "law_rows", "route"]

PERFECT, BERNOULLI, GILBERT_ELLIOTT = 0, 1, 2
KINDS = {"perfect": PERFECT, "bernoulli": BERNOULLI, "gilbert_elliott": GILBERT_ELLIOTT}
# streams of the counter hash, apart from the perturbations' (1 … 5)
_S_LOSS, _S_GE_START, _S_GE_SWITCH, _S_DELAY = 21, 22, 23, 24
NONE = -1  # no message pending in a queue entry / none sent yet


class ChannelLaw(NamedTuple):
    """Each episode's channel (from its scenario's ``channel``), one row per episode."""

    kind: np.ndarray  # [B] int64, PERFECT, BERNOULLI or GILBERT_ELLIOTT
    loss: np.ndarray  # [B, 4] float64: p_gb, p_bg, loss_good, loss_bad (bernoulli: 0, 0, p_loss, p_loss)
    delay: np.ndarray  # [B] int64, the fixed (least) delay in slots
    delay_cdf: np.ndarray  # [B, L] float64, cumulative probabilities of the extra delay 0 … L − 1 (1 from the end)


class ChannelState(NamedTuple):
    """What the channel carries from slot to slot, per episode (H = the largest delay + 1).

    The queues are shift registers indexed by age (slots since sending), shifted by one every slot of the
    episode, so a batch may widen them (a longer delay arrives) without disturbing a running episode."""

    bad: np.ndarray  # [B, M] bool, each directed link's Gilbert–Elliott state
    history: np.ndarray  # [B, N, H, 2n + p] float64, [b, j, a]: sender j's message of a slots ago
    pending: np.ndarray  # [B, M, H] int64, [b, e, a]: arrival slot of link e's message of a slots ago (or NONE)
    last_arrival: np.ndarray  # [B, M] int64, the arrival slot of the link's latest queued message (in order)
    latest: np.ndarray  # [B, N] int64, the slot of each agent's latest message
    holds_latest: np.ndarray  # [B, M] bool, the receiver holds the sender's latest message
    lost: np.ndarray  # [B, M] bool, the link lost the message sent in the last slot
    acked: np.ndarray  # [B, N] float64, fraction of each sender's neighbours holding its latest message


def empty_state(B: int, N: int, M: int, H: int, width: int) -> ChannelState:
    """A channel state for B episodes of N agents, M directed-edge rows, delays below H, messages of ``width``."""
    return ChannelState(
        bad=np.zeros((B, M), dtype=np.bool_),
        history=np.zeros((B, N, H, width)),
        pending=np.full((B, M, H), NONE, dtype=np.int64),
        last_arrival=np.full((B, M), NONE, dtype=np.int64),
        latest=np.full((B, N), NONE, dtype=np.int64),
        holds_latest=np.zeros((B, M), dtype=np.bool_),
        lost=np.zeros((B, M), dtype=np.bool_),
        acked=np.ones((B, N)),
    )


@njit(cache=True, _nrt=False)
def _link_step(kind, loss, seed, link, k, bad):
    """The Gilbert–Elliott state of a link at slot k from its state at k − 1 (bernoulli, perfect: unchanged)."""
    if kind != GILBERT_ELLIOTT:
        return False
    p_gb, p_bg = loss[0], loss[1]
    if k == 0:
        total = p_gb + p_bg
        pi_bad = 0.0 if total == 0.0 else p_gb / total
        return uniform01(seed, _S_GE_START, link, 0, 0) < pi_bad
    u = uniform01(seed, _S_GE_SWITCH, link, k, 0)
    if bad:
        return not (u < p_bg)
    return u < p_gb


@njit(cache=True, _nrt=False)
def route(keys, slots, active, broadcast, X, width, nbr_ptr, nbr_idx, law_t, state_t, arrive, content, version):
    """The deliveries of the coming slot of every active episode b (its slot k = slots[b]).

    keys [B] uint64 (the episodes' hash keys), broadcast [B, N] bool (the slot's decisions), X [B, N, S] (the
    state at the slot's start: a message is its sender's first ``width`` = 2n + p columns), nbr_ptr [B, N + 1]
    and nbr_idx [B, M] the graphs' CSR lists (row i: receiver i; entry e: sender nbr_idx[b, e]), law a
    ChannelLaw, state a ChannelState (updated). Fills arrive [B, M] and content [B, M, width] for the kernel,
    version [B, M] (which message each edge holds and since when: k·128 + its age, unique as delays stay below
    128 slots) and state.lost / state.acked. At k = 0 every message is delivered at once (the initialisation, D8).
    ``law_t`` and ``state_t`` are the two as plain tuples (named again here: kernels module docstring).
    Compiled without numba's runtime, as the kernels: it allocates nothing, and with the runtime every episode's
    views of the law and the state were reference-counted (≈ 1 % of a per-edge slot, perf).
    """
    law = ChannelLaw(*law_t)
    state = ChannelState(*state_t)
    B, N = broadcast.shape
    H = state.history.shape[2]
    L = law.delay_cdf.shape[1]
    for b in range(B):
        if not active[b]:
            continue
        k = slots[b]
        seed = keys[b]
        kind = law.kind[b]
        loss = law.loss[b]
        for j in range(N):  # age every queued message by one slot
            for a in range(H - 1, 0, -1):
                for c in range(width):
                    state.history[b, j, a, c] = state.history[b, j, a - 1, c]
            if broadcast[b, j]:
                for c in range(width):
                    state.history[b, j, 0, c] = X[b, j, c]
                state.latest[b, j] = k
        for i in range(N):
            for e in range(nbr_ptr[b, i], nbr_ptr[b, i + 1]):
                j = nbr_idx[b, e]
                link = i * N + j  # receiver i, sender j: independent of the CSR's padding and order
                bad = _link_step(kind, loss, seed, link, k, state.bad[b, e])
                state.bad[b, e] = bad
                state.lost[b, e] = False
                for a in range(H - 1, 0, -1):
                    state.pending[b, e, a] = state.pending[b, e, a - 1]
                state.pending[b, e, 0] = NONE
                if broadcast[b, j]:
                    p = loss[3] if bad else loss[2]
                    if k > 0 and kind != PERFECT and uniform01(seed, _S_LOSS, link, k, 0) < p:
                        state.lost[b, e] = True
                    else:
                        d = 0
                        if k > 0:
                            d = law.delay[b]
                            if L > 1:
                                u = uniform01(seed, _S_DELAY, link, k, 0)
                                x = 0
                                while x < L - 1 and u >= law.delay_cdf[b, x]:
                                    x += 1
                                d += x
                        a = k + d
                        if a < state.last_arrival[b, e]:
                            a = state.last_arrival[b, e]  # in order: wait for the earlier message
                        state.last_arrival[b, e] = a
                        state.pending[b, e, 0] = a
                    state.holds_latest[b, e] = False  # its latest message is not (yet) there
                # deliveries of slot k: the newest message arriving now resets the estimate
                arrive[b, e] = False
                for a in range(H):  # youngest first
                    if state.pending[b, e, a] == k:
                        state.pending[b, e, a] = NONE
                        if not arrive[b, e]:
                            arrive[b, e] = True
                            version[b, e] = k * 128 + a
                            for c in range(width):
                                content[b, e, c] = state.history[b, j, a, c]
                            if k - a == state.latest[b, j]:
                                state.holds_latest[b, e] = True
        # acknowledgements: what each sender will learn at its next decision (K symmetric: i's neighbours
        # are the receivers of its messages)
        for j in range(N):
            state.acked[b, j] = 0.0
        for i in range(N):
            for e in range(nbr_ptr[b, i], nbr_ptr[b, i + 1]):
                if state.holds_latest[b, e]:
                    state.acked[b, nbr_idx[b, e]] += 1.0
        for j in range(N):
            deg = nbr_ptr[b, j + 1] - nbr_ptr[b, j]
            state.acked[b, j] = state.acked[b, j] / deg if deg > 0 else 1.0


def law_rows(channels: list) -> ChannelLaw:
    """The ChannelLaw of a list of :class:`etc_marl.scenario.Channel`, one row each."""
    B = len(channels)
    L = max([1] + [1 + c.max_extra_delay for c in channels])
    kind = np.array([KINDS[c.kind] for c in channels], dtype=np.int64)
    loss = np.zeros((B, 4))
    cdf = np.ones((B, L))
    for b, c in enumerate(channels):
        if c.kind == "bernoulli":
            loss[b] = (0.0, 0.0, c.p_loss, c.p_loss)
        elif c.kind == "gilbert_elliott":
            loss[b] = (c.p_gb, c.p_bg, c.loss_good, c.loss_bad)
        if c.delay_probs is not None:
            cum = np.cumsum(np.array(c.delay_probs, dtype=np.float64))
            cdf[b, : cum.size] = cum
            cdf[b, cum.size - 1 :] = 1.0  # the last extra delay takes what rounding leaves
    delay = np.array([c.delay for c in channels], dtype=np.int64)
    return ChannelLaw(kind, loss, delay, cdf)
