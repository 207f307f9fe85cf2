"""Perturbations d_i(t), drawn outside the kernel from the episode's seed: counter-based, so that the value
at slot k of agent i is a function of (seed, agent, slot) and not of the horizon — the first 2 s of a 2 s
and of a 6 s episode with the same seed see the same perturbations.

Three processes, each bounded by a level D_max so that Theorem 1's assumption on the perturbation
(‖d_i‖ ≤ D_max, arXiv 1709.06652, A5) still holds; the level may differ per agent (``dmax [B, N]``):

``iid``    the paper's draw (docs/DECISIONS.md D6): components iid U(−D_max/√3, D_max/√3), held over a slot.
``gusts``  a two-state Markov chain per agent, calm ⇄ gust, with mean durations ``calm`` and ``gust`` [s]; in a
           gust the components are iid as above at the agent's level D_max, in a calm at ``calm_level``·D_max.
           The intermittent bursts event-triggering exists for.
``ou``     a slowly varying current: each component an Ornstein–Uhlenbeck process with time constant ``tau`` [s]
           and stationary standard deviation ``sigma``·D_max/√3, clipped to ±D_max/√3 (so ‖d_i‖ ≤ D_max), held
           over a slot; started from its stationary law.

The uniform numbers come from a counter-based generator: a 64-bit hash (SplitMix64's finaliser, Steele et
al., "Fast splittable pseudorandom number generators", OOPSLA 2014) of (seed, stream, agent, slot,
component). The Markov chain and the OU recursion carry their state from slot to slot, and every slot's
step uses the numbers of that slot only, so a prefix of an episode never depends on what comes after it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GUSTS", "IID", "OU", "PROCESSES", "episode_key", "fill", "law", "uniform01"]

IID, GUSTS, OU = 0, 1, 2
PROCESSES = {"iid": IID, "gusts": GUSTS, "ou": OU}
# independent streams of the hash, one per use
_S_IID, _S_GUST_SWITCH, _S_GUST_START, _S_OU_NORMAL, _S_OU_START = 1, 2, 3, 4, 5
_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


@njit(cache=True, inline="always")
def _mix(z):
    """SplitMix64's finaliser: a bijection of uint64 with full avalanche."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def uniform01(seed, stream, agent, slot, comp):
    """A uniform number in [0, 1) that is a function of its five integer arguments only."""
    golden = np.uint64(0x9E3779B97F4A7C15)
    h = _mix(np.uint64(seed) + golden * np.uint64(stream + 1))
    h = _mix(h + golden * np.uint64(agent + 1))
    h = _mix(h + golden * np.uint64(slot + 1))
    h = _mix(h + golden * np.uint64(comp + 1))
    return float(h >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _normal(seed, stream, agent, slot, comp):
    """A standard normal number from two counter uniforms (Box–Muller)."""
    u1 = 1.0 - uniform01(seed, stream, agent, slot, 2 * comp)  # in (0, 1]: log is finite
    u2 = uniform01(seed, stream, agent, slot, 2 * comp + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, nogil=True)
def fill(process, seeds, start, dmax, dt, params, state, out):
    """Perturbations of the slots start[e] … start[e] + C − 1 of episodes e, into out [E, C, N, n].

    Each episode has its own law (D36): process [E] (int64: IID, GUSTS or OU) and params [E, 4] (gusts: calm,
    gust, calm_level; ou: tau, sigma; iid: unused). seeds [E] (uint64), start [E] (int64: the first slot of the
    chunk), dmax [E, N] (each agent's level), state [E, N, n] carried between chunks (gusts: 1.0 in a gust,
    0.0 calm, in component 0; ou: the current value). A chunk that starts at slot 0 initialises the state from
    the seed. Episode e's values depend on its own rows only, so the episodes of one call may mix processes.
    """
    E, C, N, n = out.shape
    for e in range(E):
        seed = seeds[e]
        pr = process[e]
        for i in range(N):
            h = dmax[e, i] / math.sqrt(3.0)
            for c in range(C):
                k = start[e] + c
                if pr == IID:
                    for j in range(n):
                        out[e, c, i, j] = h * (2.0 * uniform01(seed, _S_IID, i, k, j) - 1.0)
                elif pr == GUSTS:
                    calm, gust, calm_level = params[e, 0], params[e, 1], params[e, 2]
                    if k == 0:  # stationary start: in a gust with probability gust/(calm + gust)
                        state[e, i, 0] = 1.0 if uniform01(seed, _S_GUST_START, i, 0, 0) < gust / (calm + gust) else 0.0
                    else:
                        u = uniform01(seed, _S_GUST_SWITCH, i, k, 0)
                        if state[e, i, 0] == 1.0:
                            if u < dt / gust:
                                state[e, i, 0] = 0.0
                        elif u < dt / calm:
                            state[e, i, 0] = 1.0
                    level = h if state[e, i, 0] == 1.0 else calm_level * h
                    for j in range(n):
                        out[e, c, i, j] = level * (2.0 * uniform01(seed, _S_IID, i, k, j) - 1.0)
                else:  # OU, exact discretisation of dx = −x/τ dt + s√(2/τ) dW, clipped to the bound
                    tau, sigma = params[e, 0], params[e, 1]
                    s = sigma * h
                    a = math.exp(-dt / tau)
                    for j in range(n):
                        if k == 0:
                            x = s * _normal(seed, _S_OU_START, i, 0, j)
                        else:
                            x = a * state[e, i, j] + s * math.sqrt(1.0 - a * a) * _normal(seed, _S_OU_NORMAL, i, k, j)
                        state[e, i, j] = x  # the unclipped process, so the clip does not bias its dynamics
                        out[e, c, i, j] = min(max(x, -h), h)
    return out


def law(perturbation) -> tuple[int, np.ndarray]:
    """(process id, params [4]) of a scenario's ``perturbation`` (:class:`etc_marl.scenario.schema.Perturbation`),
    one episode's row of :func:`fill`'s ``process`` and ``params``."""
    if perturbation.process == "gusts":
        return GUSTS, np.array([perturbation.calm, perturbation.gust, perturbation.calm_level, 0.0])
    if perturbation.process == "ou":
        return OU, np.array([perturbation.tau, perturbation.sigma, 0.0, 0.0])
    return IID, np.zeros(4)


def episode_key(seed: int) -> np.uint64:
    """The hash key of an episode seed (any non-negative int below 2⁶⁴)."""
    return np.uint64(int(seed) & 0xFFFFFFFFFFFFFFFF)
