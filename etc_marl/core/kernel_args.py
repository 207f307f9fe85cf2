"""The named arguments of the compiled kernels (:mod:`etc_marl.core.kernels`).

Each is a ``typing.NamedTuple`` of arrays or scalars, which numba passes between compiled functions as a
plain struct (no reference counting, so ``_nrt=False`` holds). The formation's graphs are
:class:`etc_marl.core.formation.Graphs`, also a NamedTuple.

Each episode of a batch may be a different mission of the same system (its own offsets, K, true θ, starts,
D_max and horizon): what differs is held per episode (``Missions``, ``Graphs``, ``Episodes.q1s0``) and the
kernels hand the per-agent formulas episode b's rows as one episode's :class:`Agents` and ``Graph``; what
the episodes share (gains, η, Δt, the model, …) is ``Params``.

Shapes: B episodes, N agents, n coordinates, p parameters, S = 4n + 2p (:mod:`etc_marl.core.layout`),
C slots of drawn perturbations, W = numba's maximum number of threads, M = the graphs' CSR width (2 E_max:
one row per directed edge, receiver i ← sender j).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Episodes(NamedTuple):
    """The state of the B episodes, updated in place by every slot."""

    X: np.ndarray  # [B, N, S] float64, the per-agent state vector (layout)
    theta_msg: np.ndarray  # [B, N, p] float64, θ̄ carried by each agent's last message
    slots: np.ndarray  # [B] int64, each episode's clock in slots (advanced by one per slot)
    q1s0: np.ndarray  # [B, n] float64, q₁*(0) of the reference


class Edges(NamedTuple):
    """Per-directed-edge estimates (D38), for the kernels' ``*_edges`` entry points: over a lossy or delayed
    channel the neighbours of j no longer share one estimate of j (eq. (35) fails). Row e of episode b is CSR
    entry e of its graph: the estimate receiver i (the CSR row holding e) keeps of sender j = nbr_idx[b, e],
    in the estimate columns [q_hat, S) of the state layout (the own columns are unused).
    """

    X: np.ndarray  # [B, M, S] float64, the estimates (columns [q_hat, S))
    theta_msg: np.ndarray  # [B, M, p] float64, θ̄ of the last message delivered on edge e
    arrive: np.ndarray  # [B, M] bool, edge e delivers a message in this slot (etc_marl.core.channel)
    content: np.ndarray  # [B, M, 2n + p] float64, what it delivers: (q, q̇, θ̄) of the sender when it sent
    version: np.ndarray  # [B, M] int64, which message edge e last took, and when: equal on two edges of one
    #                      sender ⇒ equal estimates (each then computed once, edges.deliver)
    rows: np.ndarray  # [M] int64, 0 … M − 1: the row of edge e's estimate (in place of nbr_idx, shared path)


class Perturbations(NamedTuple):
    """The perturbations d of the coming slots: episode b uses d[b, pos[b]], then advances pos[b] by stride."""

    d: np.ndarray  # [B, C, N, n] float64, held over each slot (D6)
    pos: np.ndarray  # [B] int64, cursor into d's second axis
    stride: int  # 1, or 0 to read row 0 of a buffer of zeros for ever (no perturbation)


class Missions(NamedTuple):
    """What each episode's scenario fixes about its agents, one row per episode."""

    offsets: np.ndarray  # [B, N, n] float64, formation offsets p_i (D1)
    theta_true: np.ndarray  # [B, N, p] float64, the true parameters θ_i (D4)
    theta_min: np.ndarray  # [p] float64, A4's lower bound (D3, D16): the model's, common to the batch
    theta_max: np.ndarray  # [p] float64, A4's upper bound


class Agents(NamedTuple):
    """What is fixed about the agents of one episode (episode b's rows of Missions, as the kernels read them)."""

    offsets: np.ndarray  # [N, n] float64, formation offsets p_i (D1)
    theta_true: np.ndarray  # [N, p] float64, the true parameters θ_i (D4)
    theta_min: np.ndarray  # [p] float64, A4's lower bound (D3, D16)
    theta_max: np.ndarray  # [p] float64, A4's upper bound


class Params(NamedTuple):
    """The scalars the kernels read, common to the episodes of a batch (its scenarios agree on them)."""

    kp: float  # k_p (eq. 17)
    kg: float  # k_g
    ks: float  # k_s
    k0: float  # k₀, weight of the tracking error (0: formation only, D15)
    gamma: float  # γ, Γ_i = γI (D2)
    b: float  # b of condition (1)
    kM: float  # k_M, bound on ‖M‖ (Theorem 1)
    kC: float  # k_C, bound on ‖C‖ / ‖q̇‖
    eta: float  # η of condition (1)
    eta2: float  # η₂ of condition (2)
    model: int  # etc_marl.models.DI or SS
    estimator: int  # etc_marl.core.estimators.CONSTANT or ACCURATE
    ref_mode: int  # etc_marl.core.reference.FORMATION_ONLY, VELOCITY, POSITION or MANOEUVRE
    ref_params: np.ndarray  # [B, N_PARAMS] float64, episode b's manoeuvre: kind and parameters (reference, D31)
    body_frame: bool  # d is given in the body frame (D6's option)
    projection: bool  # θ̄ projected onto A4's box after each RK4 step (D28)
    dt: float  # Δt, the length of a slot (D29)
    substeps: int  # RK4 steps per slot (D13)
    bound: float  # |state| beyond which an episode is ended as diverged (D21)


class Scratch(NamedTuple):
    """Work space, one set per thread (``get_thread_id()``), reused for every episode the thread steps."""

    stages: np.ndarray  # [W, 6, N, S] float64: x(t₀), the RK4 trial state and k₁…k₄
    Y: np.ndarray  # [W, n, p] float64, the regressor Y(q, q̇, x₁, x₂)
    edge_stages: np.ndarray  # [W, 6, M, S] float64: the same stages of the per-edge estimates (width 1 unused)
    edge_canon: np.ndarray  # [W, M + 1] int64, which estimate edge e holds this slot, and their count (edges.deliver)


class Outputs(NamedTuple):
    """What a slot produces, at its end time."""

    P: np.ndarray  # [B] float64, P(q, t) (eq. 3)
    eps0: np.ndarray  # [B] float64, ‖q₁ − q₁*‖ (0 without a reference)
    gbar: np.ndarray  # [B, N, n] float64, ḡ_i (eq. 14)
    sbar: np.ndarray  # [B, N, n] float64, s̄_i (eq. 17)
    sides: np.ndarray  # [B, N, 4] float64, Theorem 1's (lhs1, rhs1, lhs2, rhs2) (layout.LHS1 …)
    ctc: np.ndarray  # [B, N] bool, Theorem 1's decision for the next slot
    diverged: np.ndarray  # [B] bool, the episode was ended by divergence
    delivered: np.ndarray  # [B, N] bool, the messages sent in this slot
    messages: np.ndarray  # [B, N] int64, messages sent since the reset
    last_broadcast: np.ndarray  # [B, N] int64, slot of each agent's last message
