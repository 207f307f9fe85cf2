"""The hot path: one slot of B independent episodes, compiled with numba.

Composed from the per-agent formulas of :mod:`etc_marl.models`, :mod:`formation`, :mod:`control`,
:mod:`estimators` and :mod:`triggering`, each written once like the paper (a loop over neighbours j) on
3-tuples held in registers (:mod:`vec3`). Episodes are independent, so the slot runs ``prange`` over
episodes (``slot_parallel``) or a plain loop (``slot_serial``, cheaper for small B); the arithmetic of an
episode is the same either way, which is what makes a batch of B episodes equal B single episodes bit
for bit.

Per-agent state ``X[B, N, S]`` (S = 4n + 2p) as laid out in :mod:`etc_marl.core.layout`::

    q [n] | q̇ [n] | θ̄ [p] | q̂ [n] | q̂̇ [n] | θ̂ [p]

where (q̂, q̂̇, θ̂) is the one estimate of agent i that all its neighbours hold (eq. 35),
and ``theta_msg[B, N, p]`` is the θ̄ of agent i's last message. That sharing is exact only when every message
reaches every neighbour at once (the paper's A6). Over a lossy or delayed channel (D38) eq. (35) no longer
holds: (q̂, q̂̇, θ̂) of X is then agent i's self-estimate q̂_i^i alone — reset whenever i sends, whoever
receives; it feeds i's trigger (D39) — and each receiver keeps its own estimate of each neighbour in
``Edges.X[B, M, S]``, one row per directed edge, reset by the deliveries :mod:`etc_marl.core.channel` routes
and integrated beside X with the same RK4 stages (each distinct estimate once; an edge holding its sender's
self-estimate reads the agents' own rows: edges.deliver); the control law and Theorem 1's Σ_j term read those. The
``*_edges`` entry points take the Edges; the others pass None, for which every per-edge step of
:mod:`etc_marl.core.edges` compiles to nothing, so the shared path is the code it was before channels. Over
a perfect channel the per-edge rows equal the shared estimate bit for bit (the same resets, the same
arithmetic). Inside a slot (D29): deliver the messages
of ``broadcast[B, N]`` (reset the estimates), integrate [t, t + Δt) with RK4 and ``substeps`` steps and the
slot's perturbation ``d[B, N, n]`` held (D6, D13), then evaluate P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides at
t + Δt. An episode whose state becomes non-finite or leaves ``bound`` is put back to its state at the
start of the slot and flagged ``diverged`` (D21); later slots skip it.

Arguments are the named structures of :mod:`etc_marl.core.kernel_args` (Episodes, Perturbations, Missions,
Params, Scratch, Outputs) and the formation's Graphs. The episodes of a batch may be different missions
(offsets, K, true θ, starts, D_max, horizon per episode): an episode's slot first takes its rows of Missions
and Graphs as one episode's ``Agents`` and ``Graph`` (views, no copy), and everything below reads those, so
the per-agent formulas are those of a single episode and a mixed batch equals its episodes run one at a
time, bit for bit. The entry points (``slot_serial``, ``slot_parallel``,
``observe``) take them as plain tuples in field order and name them again on entry:
numba's dispatcher types a plain tuple on its C fast path but a namedtuple through Python, which costs
≈ 0.5 µs per namedtuple per call (measured; ≈ 15 % of a B = 1 slot for the seven structures). Between
compiled functions the named structures cost nothing.

The compiled functions are built with ``_nrt=False``: they never allocate, and without numba's runtime
no array argument or view is reference-counted. With it, every call of the right-hand side paid ~30
atomic increments/decrements for its array arguments, half of the kernel's time (measured: 2× on one
core). Scratch space is one set per thread (``get_thread_id()``), reused for every episode it steps.
"""

import math

import numpy as np
from numba import config, get_thread_id, njit, prange

from etc_marl.core import edges as edge_ops
from etc_marl.core import layout, vec3
from etc_marl.core.control import adaptation_rate, control_input, sliding_terms
from etc_marl.core.estimators import ACCURATE, accurate_estimator_rhs
from etc_marl.core.formation import Graphs, episode_graph, formation_gradient_bar, potential_energy_episode
from etc_marl.core.kernel_args import Agents, Edges, Episodes, Missions, Outputs, Params, Perturbations, Scratch
from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.core.reference import FORMATION_ONLY, agent_target3, reference3
from etc_marl.core.triggering import trigger_sides
from etc_marl.models import DI, SS, coriolis_mul, mass_div, n_dim, n_params

# the stages of a thread's RK4 scratch, Scratch.stages[w, N_STAGE, N, S]
X0, XT, K1, K2, K3, K4 = range(6)  # x(t₀) (restored on divergence), the trial state, k₁ … k₄
N_STAGE = 6


@njit(cache=True, _nrt=False, inline="always")
def _episode_agents(missions, b):
    """Episode b's Agents: views of its rows of the batch's Missions (no copy)."""
    return Agents(missions.offsets[b], missions.theta_true[b], missions.theta_min, missions.theta_max)


@njit(cache=True, _nrt=False, inline="always")
def _agent_terms(i, Xb, est, rows, n, p, ref, offsets, graph, prm):
    """Agent i's q_i, q̇_i, reference (q_i*, q̇_i*, q̈_i*) and ḡ_i, s̄_i, p̄_i, p̄̇_i (3-tuples); its estimates of
    its neighbours as formation.formation_gradient_bar reads them (est, rows None: the shared ones)."""
    qi = vec3.load(Xb, i, layout.q(n, p), n)
    qdi = vec3.load(Xb, i, layout.qd(n, p), n)
    q1s, qsd, qsdd = ref  # q̇_i* = q̇₁*, q̈_i* = q̈₁*
    qs = agent_target3(i, q1s, offsets, n)  # q_i* = q₁* + p_i − p₁
    gb, gbd = formation_gradient_bar(
        i, Xb, est, rows, n, p, qi, qdi, offsets, graph, prm.k0, vec3.sub(qi, qs), vec3.sub(qdi, qsd)
    )
    sb, pb, pbd = sliding_terms(gb, gbd, qdi, qsd, qsdd, prm.kp)
    return qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd


@njit(cache=True, _nrt=False)
def _rhs(Xb, theta_msg_b, t, dX, d_b, b, q1s0, agents, graph, prm, Y, est, rows, rate_args, model):
    """dX[N, S] = dX/dt of episode b at time t: the closed loop and the estimators.

    Xb [N, S] the state, theta_msg_b [N, p] the θ̄ of each agent's last message, d_b [N, n] the slot's
    perturbation, q1s0 [B, n] the references' starts, Y [n, p] scratch. est, rows, rate_args: the per-edge
    estimates the neighbours' terms read and (estimates, their messages' θ̄, their rates) for
    :func:`etc_marl.core.edges.rates`; all None on the shared path (edges.stage). model: the model id, an
    integer literal in a model-specialised kernel (n and p are then compile-time constants).
    """
    N = Xb.shape[0]
    n = n_dim(model, agents.offsets.shape[1])
    p = n_params(model, agents.theta_true.shape[1])
    Q = layout.q(n, p)
    QD = layout.qd(n, p)
    TH = layout.theta_bar(n, p)
    QH = layout.q_hat(n, p)
    QHD = layout.qd_hat(n, p)
    ref = reference3(prm.ref_mode, prm.ref_params, t, q1s0, b, n)
    for i in range(N):
        qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd = _agent_terms(i, Xb, est, rows, n, p, ref, agents.offsets, graph, prm)
        tau = control_input(model, Xb, i, TH, qi, qdi, sb, gb, pb, pbd, prm.ks, prm.kg)
        # true dynamics: M(q) q̈ = τ + d − C(q, q̇) q̇ with the true θ (eq. 1)
        d = vec3.load(d_b, i, 0, n)
        if prm.body_frame:  # d_b in the body frame: d = J(ψ) d_b (D6's option)
            c = math.cos(qi[2])
            s = math.sin(qi[2])
            d = (c * d[0] - s * d[1], s * d[0] + c * d[1], d[2])
        rhs = vec3.sub(vec3.add(tau, d), coriolis_mul(model, agents.theta_true, i, 0, qi, qdi, qdi))
        vec3.store(dX, i, Q, n, qdi)
        vec3.store(dX, i, QD, n, mass_div(model, agents.theta_true, i, 0, qi, rhs))
        adaptation_rate(model, prm.gamma, qi, qdi, pbd, pb, sb, Y, dX, i, TH)  # θ̄̇_i
        if prm.estimator == ACCURATE:
            qh = vec3.load(Xb, i, QH, n)
            qhd = vec3.load(Xb, i, QHD, n)
            vec3.store(dX, i, QH, n, qhd)
            accurate_estimator_rhs(model, i, Xb, n, p, theta_msg_b, qh, qhd, qs, qsd, qsdd, prm, Y, dX)
        else:  # constant estimator: q̂, q̂̇, θ̂ held (D10)
            for k in range(QH, layout.state_size(n, p)):
                dX[i, k] = 0.0
    edge_ops.rates(rate_args, t, ref, agents, graph, prm, Y, model)


@njit(cache=True, _nrt=False, inline="always")
def _project_onto_box(Xb, col, theta_min, theta_max):
    """Clip the p parameters at column col of every agent of Xb [N, S] to A4's box [θ_min, θ_max] [p] (D28).

    The projection of adaptive control (Ioannou & Sun, Robust Adaptive Control, 1996, "adaptive laws with
    projection"): in continuous time it removes the component of θ̄̇ that points out of the convex set
    when θ̄ is on its boundary, which keeps θ̄ in the set and can only decrease the Lyapunov function's
    derivative (Δθᵀ Γ⁻¹ Pr(τ) ≤ Δθᵀ Γ⁻¹ τ for θ inside the set). Here it is applied to the integrator's
    result instead: after each RK4 step θ̄ is replaced by its Euclidean projection onto the box, which for a
    box is the entry-wise clip (and with Γ = γI the Γ-weighted projection is the Euclidean one). Zeroing the
    outward rate at the boundary alone would not keep θ̄ inside: an RK4 step taken from inside the box can
    end outside it.
    """
    for i in range(Xb.shape[0]):
        for m in range(theta_min.shape[0]):
            th = Xb[i, col + m]
            if th < theta_min[m]:
                Xb[i, col + m] = theta_min[m]
            elif th > theta_max[m]:
                Xb[i, col + m] = theta_max[m]


@njit(cache=True, _nrt=False)
def _observe_episode(b, Xb, est, rows, t, q1s0, agents, graph, prm, Y, out, model):
    """P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides of episode b (state Xb [N, S]; per-edge estimates est, rows, or
    None) at time t, into out; model the model id (as _rhs)."""
    N = Xb.shape[0]
    n = n_dim(model, agents.offsets.shape[1])
    p = n_params(model, agents.theta_true.shape[1])
    ref = reference3(prm.ref_mode, prm.ref_params, t, q1s0, b, n)
    out.P[b] = potential_energy_episode(Xb[:, layout.q(n, p) : layout.qd(n, p)], agents.offsets, graph)
    e0 = 0.0
    if prm.ref_mode != FORMATION_ONLY:
        e0 = vec3.norm(vec3.sub(vec3.load(Xb, 0, layout.q(n, p), n), ref[0]))  # ‖q₁ − q₁*‖
    out.eps0[b] = e0
    gbar = out.gbar[b]
    sbar = out.sbar[b]
    sides = out.sides[b]
    for i in range(N):
        qi, qdi, qs, qsd, qsdd, gb, sb, pb, pbd = _agent_terms(i, Xb, est, rows, n, p, ref, agents.offsets, graph, prm)
        vec3.store(gbar, i, 0, n, gb)
        vec3.store(sbar, i, 0, n, sb)
        trigger_sides(
            model,
            i,
            Xb,
            est,
            rows,
            n,
            p,
            qi,
            qdi,
            gb,
            sb,
            pb,
            pbd,
            qsd,
            graph,
            agents.theta_min,
            agents.theta_max,
            prm,
            Y,
            sides,
            i,
        )


@njit(cache=True, _nrt=False)
def deliver_messages(b, Xb, thm, broadcast, out, slot, QH, TH, p):
    """Deliver episode b's messages of this slot: (q, q̇, θ̄) of each sender resets its estimate (eq. 22) and
    θ̄ of its last message; counted in ``out``. The estimate block mirrors the own block, so the message is the
    first QH = q_hat(n, p) columns; TH = theta_bar(n, p). Xb [N, S], thm [N, p] (episode b's rows). A call, not
    inlined: numba's IR inlining (``inline="always"``) of this function lost the ``out.messages[b, i] += 1``
    (measured: every message count 0, the states unchanged)."""
    for i in range(Xb.shape[0]):
        sent = broadcast[b, i]
        out.delivered[b, i] = sent
        if sent:
            out.messages[b, i] += 1
            out.last_broadcast[b, i] = slot
            for k in range(QH):
                Xb[i, QH + k] = Xb[i, k]
            for k in range(p):
                thm[i, k] = Xb[i, TH + k]


@njit(cache=True, _nrt=False)
def _episode_slot(b, w, ep, broadcast, dist, missions, graphs, prm, scratch, out, edges, model):
    """One slot of episode b, an active one, on thread w (module docstring); edges the Edges, or None on the
    shared path (every edges.* step then compiles to nothing); model the model id (as _rhs)."""
    X = ep.X
    N = X.shape[1]
    if out.diverged[b]:  # a diverged episode does not move and sends nothing (D21)
        for i in range(N):
            out.delivered[b, i] = False
            out.ctc[b, i] = False
        ep.slots[b] += 1
        return
    agents = _episode_agents(missions, b)
    graph = episode_graph(graphs, b)
    S = X.shape[2]
    n = n_dim(model, agents.offsets.shape[1])
    p = n_params(model, agents.theta_true.shape[1])
    slot = ep.slots[b]
    t0 = slot * prm.dt
    t1 = (slot + 1) * prm.dt
    Xb = X[b]
    thm = ep.theta_msg[b]
    QH = layout.q_hat(n, p)
    TH = layout.theta_bar(n, p)
    deliver_messages(b, Xb, thm, broadcast, out, slot, QH, TH, p)
    estages = scratch.edge_stages[w]
    canon = scratch.edge_canon[w]
    edge_ops.deliver(edges, b, Xb, thm, estages, canon, graph, QH, TH, p)  # which estimate each edge holds
    stages = scratch.stages[w]
    x0 = stages[X0]
    xt = stages[XT]
    k1 = stages[K1]
    k2 = stages[K2]
    k3 = stages[K3]
    k4 = stages[K4]
    for i in range(N):
        for k in range(S):
            x0[i, k] = Xb[i, k]
    h = (t1 - t0) / prm.substeps
    Y = scratch.Y[w]
    d_b = dist.d[b, dist.pos[b]]  # the slot's perturbation, held over the slot (D6)
    dist.pos[b] += dist.stride
    q1s0 = ep.q1s0
    for st in range(prm.substeps):
        t = t0 + st * h
        est, rows, ra = edge_ops.stage(edges, b, estages, canon, K1)
        _rhs(Xb, thm, t, k1, d_b, b, q1s0, agents, graph, prm, Y, est, rows, ra, model)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + 0.5 * h * k1[i, k]
        edge_ops.trial(edges, b, estages, canon, graph, QH, 0.5 * h, K1)
        est, rows, ra = edge_ops.trial_stage(edges, b, estages, canon, K2)
        _rhs(xt, thm, t + 0.5 * h, k2, d_b, b, q1s0, agents, graph, prm, Y, est, rows, ra, model)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + 0.5 * h * k2[i, k]
        edge_ops.trial(edges, b, estages, canon, graph, QH, 0.5 * h, K2)
        est, rows, ra = edge_ops.trial_stage(edges, b, estages, canon, K3)
        _rhs(xt, thm, t + 0.5 * h, k3, d_b, b, q1s0, agents, graph, prm, Y, est, rows, ra, model)
        for i in range(N):
            for k in range(S):
                xt[i, k] = Xb[i, k] + h * k3[i, k]
        edge_ops.trial(edges, b, estages, canon, graph, QH, h, K3)
        est, rows, ra = edge_ops.trial_stage(edges, b, estages, canon, K4)
        _rhs(xt, thm, t + h, k4, d_b, b, q1s0, agents, graph, prm, Y, est, rows, ra, model)
        for i in range(N):
            for k in range(S):
                Xb[i, k] += h / 6.0 * (k1[i, k] + 2.0 * k2[i, k] + 2.0 * k3[i, k] + k4[i, k])
        edge_ops.advance(edges, b, estages, canon, graph, QH, h)
        if prm.projection:  # θ̄ kept in A4's box (D28)
            _project_onto_box(Xb, TH, agents.theta_min, agents.theta_max)
    bad = False
    for i in range(N):
        for k in range(S):
            if not (abs(Xb[i, k]) <= prm.bound):  # also catches NaN
                bad = True
    if edge_ops.out_of_bound(edges, b, canon, graph, QH, prm.bound):
        bad = True
    t_obs = t1
    if bad:
        for i in range(N):
            for k in range(S):
                Xb[i, k] = x0[i, k]
        edge_ops.restore(edges, b, estages, canon, graph, QH)
        out.diverged[b] = True
        t_obs = t0
    else:
        edge_ops.finish(edges, b, Xb, canon, graph, QH)  # every edge's row takes its estimate
    est, rows = edge_ops.observed(edges, b)
    _observe_episode(b, Xb, est, rows, t_obs, q1s0, agents, graph, prm, Y, out, model)
    # Theorem 1's decision for the next slot, from the sides just computed (a diverged episode sends nothing)
    sides = out.sides[b]
    for i in range(N):
        out.ctc[b, i] = (not bad) and (sides[i, LHS1] <= sides[i, RHS1] or sides[i, LHS2] >= sides[i, RHS2])
    ep.slots[b] += 1


# The entry points: six (slot serial / threaded, observe; shared estimates / per-edge ones), made from four
# definitions below (the serial and threaded slot are one, with `loop` range or prange) three times each by
# _entry_points: the generic ones (the model id a run-time value, Params.model, read inside every formula; both
# models' formulas compiled) and each model's own (D58: the model id a literal at compile time, so the other model's
# formulas are never compiled in and n, p are constants: for the DI the 3-tuples' third components and the
# `if n == 3` branches fold away, for the ship n = 3, p = 16). The same arithmetic, so the same bits; a one-model
# run (the README's main job is DI alone) compiles half the code. for_model picks them.
#
# `model` (None: the generic ones), `loop` and `parallel` are closure variables, compile-time constants to numba:
# the `model is None` and `parallel` tests are pruned before typing, the models' own entry points pass on a literal,
# and numba's parfor pass takes a closure's prange as it takes the global one. Each closure comes from its own call
# of a maker (a closure made in a loop would read the loop's last value when numba compiles it, lazily). numba's
# on-disk cache (0.68, numba.core.caching) names a function's index file after its __qualname__ and first line and
# keys its entries by signature, CPU and the hashes of the bytecode and of the closure's cell contents. The closures
# of one definition share that line and signature, so each is given its own __qualname__ (slot_serial,
# slot_serial_di, slot_parallel_ss, …) before njit reads it: each then has its own index and data files, as
# separate definitions had. Left as <locals> names, they would share one index, kept apart by the closure's hash
# alone, and two processes compiling two models into an empty cache at once could leave an index entry naming the
# other's data file (IndexDataCacheFile.save writes the index and the data in two steps); their compiled symbols,
# named from the qualname, would also be alike.
def _slots(model: int | None, loop, parallel: bool) -> tuple:
    """The slot's entry points (shared estimates, per-edge ones) for ``model`` (None: any), looping over the
    episodes with ``loop`` (range; prange, with ``parallel``)."""

    def slot(episodes, broadcast, active, perturbations, missions, graphs, params, scratch, outputs):
        """One slot of every active episode: one after the other (slot_serial), or spread over threads with
        ``prange`` (slot_parallel).

        episodes, perturbations, missions, graphs, params, scratch, outputs: the structures of
        :mod:`etc_marl.core.kernel_args` (and formation.Graphs) as plain tuples; broadcast [B, N] bool, the
        decisions for this slot; active [B] bool, the episodes to step. Each active episode's clock advances by
        one slot and ``outputs`` holds what the slot produced at its end. The model id is a run-time value here;
        the simulator calls each model's own entry points (:func:`for_model`, D58), these are their peer.
        """
        # named again on entry, one statement each: to pass a namedtuple into a prange body, numba (0.68) looks up
        # the call that built it, and finds none behind a tuple unpacking or a helper's return value
        ep = Episodes(*episodes)
        dist = Perturbations(*perturbations)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = Scratch(*scratch)
        out = Outputs(*outputs)
        m = prm.model if model is None else model
        for b in loop(ep.X.shape[0]):
            # the others (finished, or held while others are reset) are left as they are; tested here, not inside
            # the call, whose ~30 array arguments cost ≈ 45 ns even to return at once: a batch of mixed horizons or
            # an autoreset holds many inactive episodes
            if active[b]:
                w = get_thread_id() if parallel else 0  # the thread's scratch
                _episode_slot(b, w, ep, broadcast, dist, msn, grs, prm, scr, out, None, m)

    # the entry points of the per-edge estimates (D38): as the shared ones, with the Edges (edges) last
    def slot_edges(episodes, broadcast, active, perturbations, missions, graphs, params, scratch, outputs, edges):
        """:func:`slot_serial` / :func:`slot_parallel` with one estimate per directed edge (``edges``: the Edges as
        a plain tuple)."""
        ep = Episodes(*episodes)
        dist = Perturbations(*perturbations)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = Scratch(*scratch)
        out = Outputs(*outputs)
        edg = Edges(*edges)
        m = prm.model if model is None else model
        for b in loop(ep.X.shape[0]):
            if active[b]:
                w = get_thread_id() if parallel else 0
                _episode_slot(b, w, ep, broadcast, dist, msn, grs, prm, scr, out, edg, m)

    return slot, slot_edges


def _observers(model: int | None) -> tuple:
    """The observation's entry points (shared estimates, per-edge ones) for ``model`` (None: any)."""

    def observe(episodes, times, missions, graphs, params, scratch, outputs):
        """P, ‖ε₀‖, ḡ, s̄ and Theorem 1's sides of every episode at its time times[b] [B], without integrating
        (the other arguments as :func:`slot_serial`)."""
        ep = Episodes(*episodes)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = Scratch(*scratch)
        out = Outputs(*outputs)
        m = prm.model if model is None else model
        Y = scr.Y[0]
        for b in range(ep.X.shape[0]):
            agents = _episode_agents(msn, b)
            graph = episode_graph(grs, b)
            _observe_episode(b, ep.X[b], None, None, times[b], ep.q1s0, agents, graph, prm, Y, out, m)

    def observe_edges(episodes, times, missions, graphs, params, scratch, outputs, edges):
        """:func:`observe` with one estimate per directed edge."""
        ep = Episodes(*episodes)
        msn = Missions(*missions)
        grs = Graphs(*graphs)
        prm = Params(*params)
        scr = Scratch(*scratch)
        out = Outputs(*outputs)
        edg = Edges(*edges)
        m = prm.model if model is None else model
        Y = scr.Y[0]
        for b in range(ep.X.shape[0]):
            agents = _episode_agents(msn, b)
            graph = episode_graph(grs, b)
            _observe_episode(b, ep.X[b], edg.X[b], edg.rows, times[b], ep.q1s0, agents, graph, prm, Y, out, m)

    return observe, observe_edges


def _entry_points(model: int | None, suffix: str) -> tuple:
    """The six entry points (slot_serial, slot_parallel, observe, slot_serial_edges, slot_parallel_edges,
    observe_edges) for model id ``model`` alone, or for any model (None: the generic ones), named with ``suffix``
    appended; compiled lazily, on first call."""
    serial, serial_edges = _slots(model, range, False)
    threaded, threaded_edges = _slots(model, prange, True)
    observe, observe_edges = _observers(model)
    made = []
    for name, fn, parallel in (
        ("slot_serial", serial, False),
        ("slot_parallel", threaded, True),
        ("observe", observe, False),
        ("slot_serial_edges", serial_edges, False),
        ("slot_parallel_edges", threaded_edges, True),
        ("observe_edges", observe_edges, False),
    ):
        if model is not None:
            fn.__doc__ = f":func:`{name}` for model id {model} alone (Params.model must be it)."
        made.append(compiled_as(fn, name + suffix, parallel))
    return tuple(made)


def compiled_as(fn, name: str, parallel: bool):
    """``fn`` (a closure of an entry point's maker) compiled as the entry point ``name``: named so before njit reads
    the name, for the on-disk cache's file names of its own (above)."""
    fn.__name__ = fn.__qualname__ = name
    # nogil on the serial ones: a process may run several simulators at once in threads (analysis.family_compare's
    # run_grouped, D73); the threaded ones start numba's own threads instead
    return njit(cache=True, _nrt=False, parallel=parallel, nogil=not parallel)(fn)


slot_serial, slot_parallel, observe, slot_serial_edges, slot_parallel_edges, observe_edges = _entry_points(None, "")
_DI_KERNELS = _entry_points(DI, "_di")
_SS_KERNELS = _entry_points(SS, "_ss")
slot_serial_di, slot_parallel_di, observe_di, slot_serial_edges_di, slot_parallel_edges_di, observe_edges_di = (
    _DI_KERNELS
)
slot_serial_ss, slot_parallel_ss, observe_ss, slot_serial_edges_ss, slot_parallel_edges_ss, observe_edges_ss = (
    _SS_KERNELS
)
_GENERIC = (slot_serial, slot_parallel, observe, slot_serial_edges, slot_parallel_edges, observe_edges)
_OWN_KERNELS = {DI: dict(zip(_GENERIC, _DI_KERNELS, strict=True)), SS: dict(zip(_GENERIC, _SS_KERNELS, strict=True))}


def for_model(kernel, model: int):
    """The entry point to call for a batch of model id ``model``: that model's own one, compiled for it alone
    with the model id a literal (D58), in place of the generic ``kernel`` (which branches on Params.model at
    run time inside every formula, and compiles both models' formulas)."""
    return _OWN_KERNELS[model][kernel]


def empty_scratch(N: int, n: int, p: int, M: int = 1) -> Scratch:
    """Scratch buffers for N agents of a model with n coordinates and p parameters, one set per thread; the
    stages of M rows of per-edge estimates (1: a placeholder, on the shared path).

    Sized for numba's maximum number of threads (``NUMBA_NUM_THREADS``), not the current one: a later
    ``numba.set_num_threads`` can raise the current count up to that maximum, and the kernel, compiled without
    bounds checks, indexes the scratch by ``get_thread_id()``.
    """
    threads = max(1, config.NUMBA_NUM_THREADS)
    S = layout.state_size(n, p)
    return Scratch(
        stages=np.zeros((threads, N_STAGE, N, S)),
        Y=np.zeros((threads, n, p)),
        edge_stages=np.zeros((threads, N_STAGE, max(1, M), S)),
        edge_canon=np.zeros((threads, max(1, M) + 1), dtype=np.int64),
    )
