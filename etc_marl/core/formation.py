"""The formation: offsets p_i, spring matrix K (as an edge list), potential energy and its gradients.

r*_ij = p_i − p_j (D1). Neighbours of i are the j with k_ij ≠ 0 (D9), stored in CSR form
(``nbr_ptr[i]:nbr_ptr[i+1]`` indexes ``nbr_idx``/``nbr_w``) for the per-agent loops of the kernel, and as an
undirected edge list (i < j) for P. :class:`Graph` is one episode's graph; :class:`Graphs` holds the graphs
of a batch whose episodes may each have their own K (a scenario family's missions), padded to the largest,
and :func:`episode_graph` gives the compiled kernels episode b's rows as a Graph, so the per-agent formulas
read one graph whichever batch they run in.
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from etc_marl.core import edges, layout


class Graph(NamedTuple):
    """Edge list (i < j, weight k_ij) and CSR neighbour lists of a symmetric K.

    A NamedTuple, so that the compiled kernels take it as one argument (:mod:`etc_marl.core.kernel_args`).
    """

    edge_i: np.ndarray  # [E] int64
    edge_j: np.ndarray  # [E] int64
    edge_w: np.ndarray  # [E] float64
    nbr_ptr: np.ndarray  # [N + 1] int64
    nbr_idx: np.ndarray  # [2E] int64
    nbr_w: np.ndarray  # [2E] float64
    alpha_M: float  # α_M = max_i Σ_j k_ij, Theorem 1's constant of this K (D17)

    @classmethod
    def from_K(cls, K: np.ndarray) -> "Graph":
        """The graph of a symmetric K [N, N]."""
        i, j = np.nonzero(np.triu(K, 1))
        N = K.shape[0]
        ptr = np.zeros(N + 1, dtype=np.int64)
        idx, w = [], []
        for a in range(N):
            nb = np.flatnonzero(K[a])
            idx.extend(nb.tolist())
            w.extend(K[a, nb].tolist())
            ptr[a + 1] = ptr[a] + nb.size
        return cls(
            i.astype(np.int64),
            j.astype(np.int64),
            K[i, j].astype(np.float64),
            ptr,
            np.array(idx, dtype=np.int64),
            np.array(w, dtype=np.float64),
            float(K.sum(axis=1).max()),
        )

    @property
    def num_edges(self) -> int:
        return int(self.edge_i.size)


class Graphs(NamedTuple):
    """The graphs of B episodes, each its own K [N, N] (same N), padded to a common width.

    Episode b's edge list is ``edge_*[b, :num_edges[b]]`` and its CSR neighbour lists ``nbr_ptr[b]`` into
    ``nbr_idx[b]``/``nbr_w[b]``, in the order of :meth:`Graph.from_K`; entries past them are padding (0) and
    never read. A NamedTuple for the kernels (:mod:`etc_marl.core.kernel_args`), which take episode b's rows
    as a :class:`Graph` (:func:`episode_graph`).
    """

    edge_i: np.ndarray  # [B, E_max] int64
    edge_j: np.ndarray  # [B, E_max] int64
    edge_w: np.ndarray  # [B, E_max] float64
    num_edges: np.ndarray  # [B] int64, E_b
    nbr_ptr: np.ndarray  # [B, N + 1] int64
    nbr_idx: np.ndarray  # [B, 2 E_max] int64
    nbr_w: np.ndarray  # [B, 2 E_max] float64
    alpha_M: np.ndarray  # [B] float64, α_M of each episode's K

    @classmethod
    def from_K(cls, K: np.ndarray, width: int = 0) -> "Graphs":
        """The graphs of K [B, N, N] (each symmetric), padded to max(width, the largest E_b) edges.

        Vectorised over episodes; the same arrays, entry for entry, as :meth:`Graph.from_K` of each K[b].
        """
        K = np.ascontiguousarray(K, dtype=np.float64)
        B, N = K.shape[0], K.shape[1]
        nz = K != 0.0
        deg = nz.sum(axis=2)  # [B, N]
        ptr = np.zeros((B, N + 1), dtype=np.int64)
        np.cumsum(deg, axis=1, out=ptr[:, 1:])
        eb, ib, jb = np.nonzero(np.triu(K, 1))  # row-major: episode, then i, then j, as Graph.from_K per episode
        num_edges = np.bincount(eb, minlength=B).astype(np.int64)
        E = max(int(width), int(num_edges.max()))
        g = cls(
            np.zeros((B, E), dtype=np.int64),
            np.zeros((B, E), dtype=np.int64),
            np.zeros((B, E)),
            num_edges,
            ptr,
            np.zeros((B, 2 * E), dtype=np.int64),
            np.zeros((B, 2 * E)),
            # one K at a time, as Graph.from_K: numpy sums a row of a 3-D stack in another order (other last bits)
            np.array([float(Kb.sum(axis=1).max()) for Kb in K]),
        )
        col = np.arange(eb.size) - (np.cumsum(num_edges) - num_edges)[eb]  # position inside episode eb's list
        g.edge_i[eb, col] = ib
        g.edge_j[eb, col] = jb
        g.edge_w[eb, col] = K[eb, ib, jb]
        ea, a, j = np.nonzero(nz)  # each row a's neighbours ascending, rows in order: the CSR lists
        total = ptr[:, -1]
        col = np.arange(ea.size) - (np.cumsum(total) - total)[ea]
        g.nbr_idx[ea, col] = j
        g.nbr_w[ea, col] = K[ea, a, j]
        return g

    @classmethod
    def empty(cls, B: int, N: int, width: int = 1) -> "Graphs":
        """B episodes of N agents with no edges yet (room for ``width`` each), to be filled by :meth:`put`."""
        return cls(
            np.zeros((B, width), dtype=np.int64),
            np.zeros((B, width), dtype=np.int64),
            np.zeros((B, width)),
            np.zeros(B, dtype=np.int64),
            np.zeros((B, N + 1), dtype=np.int64),
            np.zeros((B, 2 * width), dtype=np.int64),
            np.zeros((B, 2 * width)),
            np.zeros(B),
        )

    @property
    def width(self) -> int:
        """E_max, the edges each episode's rows have room for."""
        return int(self.edge_i.shape[1])

    def episode(self, b: int) -> Graph:
        """Episode b's graph (views of its rows): what the kernels take, :func:`episode_graph` run as Python."""
        g = episode_graph.py_func(self, b)
        return g._replace(alpha_M=float(g.alpha_M))

    def put(self, rows: np.ndarray, new: "Graphs") -> "Graphs":
        """Episodes ``rows`` [k] take the k graphs of ``new``, in place; when they do not fit, a wider copy
        is returned instead (the caller rebinds it), so keep the result."""
        g = self
        if new.width > self.width:
            g = _widen(self, new.width)
        E, E2 = new.width, 2 * new.width
        g.edge_i[rows] = 0
        g.edge_j[rows] = 0
        g.edge_w[rows] = 0.0
        g.nbr_idx[rows] = 0
        g.nbr_w[rows] = 0.0
        g.edge_i[rows, :E] = new.edge_i
        g.edge_j[rows, :E] = new.edge_j
        g.edge_w[rows, :E] = new.edge_w
        g.nbr_idx[rows, :E2] = new.nbr_idx
        g.nbr_w[rows, :E2] = new.nbr_w
        g.num_edges[rows] = new.num_edges
        g.nbr_ptr[rows] = new.nbr_ptr
        g.alpha_M[rows] = new.alpha_M
        return g


def _widen(g: Graphs, width: int) -> Graphs:
    """A copy of g with room for ``width`` edges per episode."""
    B, E = g.edge_i.shape

    def pad(a: np.ndarray, w: int) -> np.ndarray:
        out = np.zeros((B, w), dtype=a.dtype)
        out[:, : a.shape[1]] = a
        return out

    return g._replace(
        edge_i=pad(g.edge_i, width),
        edge_j=pad(g.edge_j, width),
        edge_w=pad(g.edge_w, width),
        nbr_idx=pad(g.nbr_idx, 2 * width),
        nbr_w=pad(g.nbr_w, 2 * width),
        num_edges=g.num_edges.copy(),
        nbr_ptr=g.nbr_ptr.copy(),
        alpha_M=g.alpha_M.copy(),
    )


@njit(cache=True, _nrt=False, inline="always")
def episode_graph(graphs, b):
    """Episode b's Graph: views of its rows of the batch's Graphs (no copy)."""
    E = graphs.num_edges[b]
    M = graphs.nbr_ptr[b, graphs.nbr_ptr.shape[1] - 1]
    return Graph(
        graphs.edge_i[b, :E],
        graphs.edge_j[b, :E],
        graphs.edge_w[b, :E],
        graphs.nbr_ptr[b],
        graphs.nbr_idx[b, :M],
        graphs.nbr_w[b, :M],
        graphs.alpha_M[b],
    )


def potential_energy(q: np.ndarray, offsets: np.ndarray, graph: Graph) -> np.ndarray:
    """P(q, t) of eq. (3) for q [..., N, n] → [...].

    ½ Σ_i Σ_j k_ij ‖r_ij − r*_ij‖² counts each undirected edge twice, so it is Σ_edges k_ij ‖·‖².
    """
    dev = (q[..., graph.edge_i, :] - q[..., graph.edge_j, :]) - (offsets[graph.edge_i] - offsets[graph.edge_j])
    return np.einsum("e,...e->...", graph.edge_w, np.sum(dev * dev, axis=-1))


@njit(cache=True, _nrt=False, inline="always")
def potential_energy_episode(q, offsets, graph):
    """P(q, t) (eq. 3) of one episode, q: [N, n]."""
    edge_i, edge_j, edge_w = graph.edge_i, graph.edge_j, graph.edge_w
    n = q.shape[1]
    P = 0.0
    for e in range(edge_i.shape[0]):
        a = edge_i[e]
        b = edge_j[e]
        s = 0.0
        for k in range(n):
            r = q[a, k] - q[b, k] - (offsets[a, k] - offsets[b, k])
            s += r * r
        P += edge_w[e] * s
    return P


@njit(cache=True, _nrt=False, inline="always")
def formation_gradient_bar(i, Xb, est, rows, n, p, qi, qdi, offsets, graph, k0, eps_i, epsd_i):
    """(ḡ_i, ḡ̇_i) as 3-tuples (eq. (14) and its time derivative) for agent i, from its own state and its
    estimates of its neighbours: r̄_ij = q_i − q̂_j^i, dr̄_ij = q̇_i − q̂̇_j^i (eq. 8), plus k₀ ε_i.

    Agent i's estimate of its neighbour j (CSR entry e) is row j of the episode's state Xb [N, S] when every
    neighbour of j shares one estimate of j (eq. (35); est, rows None), or row rows[e] of the per-edge
    estimates est [M, S] when they do not (D38; edges.neighbour). offsets [N, n]; qi, qdi,
    eps_i, epsd_i are 3-tuples.
    """
    QH = layout.q_hat(n, p)
    QHD = layout.qd_hat(n, p)
    nbr_ptr, nbr_idx, nbr_w = graph.nbr_ptr, graph.nbr_idx, graph.nbr_w
    g0 = k0 * eps_i[0]
    g1 = k0 * eps_i[1]
    g2 = k0 * eps_i[2]
    d0 = k0 * epsd_i[0]
    d1 = k0 * epsd_i[1]
    d2 = k0 * epsd_i[2]
    for e in range(nbr_ptr[i], nbr_ptr[i + 1]):
        j = nbr_idx[e]
        src, r = edges.neighbour(est, Xb, rows, e, j)
        w = nbr_w[e]
        g0 += w * (qi[0] - src[r, QH] - (offsets[i, 0] - offsets[j, 0]))
        g1 += w * (qi[1] - src[r, QH + 1] - (offsets[i, 1] - offsets[j, 1]))
        d0 += w * (qdi[0] - src[r, QHD])
        d1 += w * (qdi[1] - src[r, QHD + 1])
        if n == 3:
            g2 += w * (qi[2] - src[r, QH + 2] - (offsets[i, 2] - offsets[j, 2]))
            d2 += w * (qdi[2] - src[r, QHD + 2])
    return (g0, g1, g2), (d0, d1, d2)
