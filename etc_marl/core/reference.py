"""Reference trajectory q₁*(t) of the tracking scenarios, with its first two derivatives.

Kinds (``reference.kind`` of the scenario):

* ``"paper"`` — the paper prints q̇₁*(t) = [4 sin 0.4t, 4 cos 0.4t, 0.4t] (third component, the heading rate,
  only for the ship). D7 reads it as the velocity with q₁*(0) = q₁(0) ("velocity" mode, default);
  "position" mode reads the same vector as q₁*(t) itself.
* ``"lissajous"`` — q₁*(t) = c + [A_x sin(ω_x t + φ), A_y sin(ω_y t)], the ship's heading along the velocity.
* ``"legs"`` — straight legs of duration L at speed v joined by constant-rate turns of angle Δψ and
  duration R (a circular arc: q̇₁* continuous, q̈₁* bounded by v|Δψ|/R). The ship's heading turns by the
  same Δψ over the same R with a smoothstep profile, so that its ψ̈₁* is bounded too (D31).

For the two manoeuvres, "velocity" mode (default) starts the reference at agent 1's start, q₁*(0) = q₁(0)
heading included (the centre c is then q₁(0) − [A_x sin φ, 0]); "position" mode places it at
``reference.origin`` (D31). Agent i tracks q_i* = q₁* + p_i − p₁ (Table of notations, D1):
:func:`agent_targets` for arrays, :func:`agent_target3` inside the kernels.

The kernels read a reference as a mode id and, for a manoeuvre, one row of parameters per episode
(:func:`reference_params`, :func:`reference_rows`), so that the episodes of a batch may fly different ones.
"""

import math

import numpy as np
from numba import njit

from etc_marl.core import vec3

#: Mode ids: the paper kind's two modes, or a manoeuvre (its kind and parameters in the episode's row).
FORMATION_ONLY, VELOCITY, POSITION, MANOEUVRE = 0, 1, 2, 3
#: The paper kind's modes (``reference.mode``) as mode ids.
MODE_ID = {"velocity": VELOCITY, "position": POSITION}
#: A manoeuvre's kind, in column KIND of its row.
LISSAJOUS, LEGS = 1.0, 2.0
KIND_ID = {"lissajous": LISSAJOUS, "legs": LEGS}
OMEGA = 0.4

# Columns of an episode's row of reference parameters ([N_PARAMS] float64; zeros for the paper kind and
# formation only).
KIND, ANCHORED, ORIGIN_X, ORIGIN_Y = 0, 1, 2, 3  # ANCHORED 1.0: q₁*(0) = q₁(0) ("velocity" mode), else the origin
AX, AY, WX, WY, PHASE = 4, 5, 6, 7, 8  # lissajous: A_x, A_y [m], ω_x, ω_y [rad/s], φ [rad]
SPEED, LEG, TURN_ANGLE, TURN, HEADING = 4, 5, 6, 7, 8  # legs: v [m/s], L [s], Δψ [rad], R [s], ψ₀ [rad]
N_PARAMS = 9

_HALF_PI = 0.5 * math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True, _nrt=False, inline="always")
def _sinc(x):
    """sin(x)/x, 1 at 0 (the arc's chord over its length)."""
    if abs(x) < 1e-4:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


@njit(cache=True, _nrt=False)
def _velocity_angle(xd, yd, t, ax, wx, ph, wy):
    """The angle of the Lissajous velocity (ẋ, ẏ) at t, continuous in t (unwrapped).

    ẏ = A_y ω_y cos(ω_y t) keeps its sign on each interval j between the instants t_m = (π/2 + mπ)/ω_y where
    it vanishes (≥ 0 for j even), so on interval j the angle is atan2 in that half-plane plus 2π n_j. Across
    t_m the angle passes through 0 (ẋ > 0, n unchanged) or through ±π (ẋ < 0: n_{m+1} = n_m + (−1)^m).
    Taking the half-plane from j rather than from the sign of ẏ keeps the branch right at the t_m themselves.
    """
    j = int(math.floor((wy * t + _HALF_PI) / math.pi))
    turns = 0
    for m in range(j):
        if math.cos(wx * (_HALF_PI + m * math.pi) / wy + ph) < 0.0:
            turns += 1 if (m & 1) == 0 else -1
    side = 1.0 if (j & 1) == 0 else -1.0
    return math.atan2(side * abs(yd), xd) + _TWO_PI * turns


@njit(cache=True, _nrt=False)
def _lissajous3(RP, b, t, q0, n):
    """(q₁*, q̇₁*, q̈₁*) of the Lissajous kind (module docstring) as 3-tuples, parameters RP[b];
    q0 = q₁(0) as a 3-tuple."""
    ax, ay, wx, wy, ph = RP[b, AX], RP[b, AY], RP[b, WX], RP[b, WY], RP[b, PHASE]
    sx = math.sin(wx * t + ph)
    cx = math.cos(wx * t + ph)
    sy = math.sin(wy * t)
    cy = math.cos(wy * t)
    xd, yd = ax * wx * cx, ay * wy * cy
    xdd, ydd = -ax * wx * wx * sx, -ay * wy * wy * sy
    if RP[b, ANCHORED] != 0.0:
        cx0, cy0 = q0[0] - ax * math.sin(ph), q0[1]  # the centre that puts q₁*(0) at q₁(0)
    else:
        cx0, cy0 = RP[b, ORIGIN_X], RP[b, ORIGIN_Y]
    psi = psid = psidd = 0.0
    if n == 3:
        # ψ* = ∠q̇*, ψ̇* = (ẋÿ − ẏẍ)/‖q̇*‖², ψ̈* from the jerk (x⃛, y⃛) = −(A_x ω_x³ cos, A_y ω_y³ cos)
        xddd, yddd = -ax * wx * wx * wx * cx, -ay * wy * wy * wy * cy
        s2 = xd * xd + yd * yd
        psid = (xd * ydd - yd * xdd) / s2
        psidd = ((xd * yddd - yd * xddd) - 2.0 * psid * (xd * xdd + yd * ydd)) / s2
        psi = _velocity_angle(xd, yd, t, ax, wx, ph, wy)
        if RP[b, ANCHORED] != 0.0:
            psi = q0[2] + (psi - math.atan2(ay * wy, ax * wx * math.cos(ph)))  # ψ*(0) = ψ₁(0)
    return ((cx0 + ax * sx, cy0 + ay * sy, psi), (xd, yd, psid), (xdd, ydd, psidd))


@njit(cache=True, _nrt=False)
def _legs3(RP, b, t, q0, n):
    """(q₁*, q̇₁*, q̈₁*) of the legs kind (module docstring) as 3-tuples, parameters RP[b];
    q0 = q₁(0) as a 3-tuple.

    Period k (length L + R) starts with course c_k = ψ₀ + kΔψ at z_k = e^{iψ₀} D Σ_{j<k} e^{ijΔψ}, D the
    displacement of one period flown from course 0 (leg vL, then the arc vR e^{iΔψ/2} sinc(Δψ/2)); the sum is
    e^{i(k−1)Δψ/2} sin(kΔψ/2)/sin(Δψ/2) (k for Δψ = 0), so any t costs the same.
    """
    v, L, dpsi, R, psi0 = RP[b, SPEED], RP[b, LEG], RP[b, TURN_ANGLE], RP[b, TURN], RP[b, HEADING]
    period = L + R
    k = float(math.floor(t / period))
    tau = min(max(t - k * period, 0.0), period)
    h = 0.5 * dpsi
    arc = v * R * _sinc(h)
    dre, dim = v * L + arc * math.cos(h), arc * math.sin(h)
    sh = math.sin(h)
    if sh == 0.0:
        mag, ang = k, 0.0
    else:
        mag, ang = math.sin(k * h) / sh, (k - 1.0) * h
    sre, sim = mag * math.cos(ang), mag * math.sin(ang)
    # z_k = e^{iψ₀} · D · S_k (complex products written out)
    pre, pim = dre * sre - dim * sim, dre * sim + dim * sre
    zx = math.cos(psi0) * pre - math.sin(psi0) * pim
    zy = math.sin(psi0) * pre + math.cos(psi0) * pim
    ck = psi0 + k * dpsi
    if tau <= L:  # on a leg
        cc, sc = math.cos(ck), math.sin(ck)
        zx += v * tau * cc
        zy += v * tau * sc
        vel = (v * cc, v * sc)
        acc = (0.0, 0.0)
        psi, psid, psidd = ck, 0.0, 0.0
    else:  # in a turn, s into it: course c_k + rs, r = Δψ/R
        s = tau - L
        r = dpsi / R
        th = r * s
        # leg vL along c_k, then the arc ∫₀ˢ v e^{i(c_k + rσ)} dσ = v s e^{i(c_k + th/2)} sinc(th/2)
        chord = v * s * _sinc(0.5 * th)
        zx += v * L * math.cos(ck) + chord * math.cos(ck + 0.5 * th)
        zy += v * L * math.sin(ck) + chord * math.sin(ck + 0.5 * th)
        cc, sc = math.cos(ck + th), math.sin(ck + th)
        vel = (v * cc, v * sc)
        acc = (-r * v * sc, r * v * cc)
        u = s / R
        # heading: smoothstep 3u² − 2u³ of the turn (D31): ψ̇* continuous, |ψ̈*| ≤ 6|Δψ|/R²
        psi = ck + dpsi * u * u * (3.0 - 2.0 * u)
        psid = dpsi * 6.0 * u * (1.0 - u) / R
        psidd = dpsi * 6.0 * (1.0 - 2.0 * u) / (R * R)
    if RP[b, ANCHORED] != 0.0:
        bx, by, bpsi = q0[0], q0[1], q0[2] - psi0  # q₁*(0) = q₁(0), ψ*(0) = ψ₁(0)
    else:
        bx, by, bpsi = RP[b, ORIGIN_X], RP[b, ORIGIN_Y], 0.0
    if n != 3:
        psi = psid = psidd = bpsi = 0.0
    return ((bx + zx, by + zy, bpsi + psi), (vel[0], vel[1], psid), (acc[0], acc[1], psidd))


@njit(cache=True, _nrt=False, inline="always")
def reference3(mode, RP, t, Q0, b, n):
    """(q₁*(t), q̇₁*(t), q̈₁*(t)) of episode b as 3-tuples: mode id ``mode``, a manoeuvre's kind and parameters
    RP[b] (RP [B, N_PARAMS]), q₁(0) = Q0[b, :n] (the start of velocity mode).

    ``mode`` FORMATION_ONLY gives q₁* = q₁*(0) and zero derivatives (k₀ = 0: no reference is used).
    The third component (heading) is zeroed for n = 2.
    """
    q0 = (Q0[b, 0], Q0[b, 1], Q0[b, 2] if n == 3 else 0.0)
    h = 1.0 if n == 3 else 0.0
    if mode == VELOCITY:
        s = math.sin(OMEGA * t)
        c = math.cos(OMEGA * t)
        # ∫₀ᵗ q̇₁* = [10(1 − cos 0.4t), 10 sin 0.4t, 0.2 t²]
        return (
            (q0[0] + 10.0 * (1.0 - c), q0[1] + 10.0 * s, q0[2] + h * 0.2 * t * t),
            (4.0 * s, 4.0 * c, h * 0.4 * t),
            (1.6 * c, -1.6 * s, h * 0.4),
        )
    if mode == POSITION:
        s = math.sin(OMEGA * t)
        c = math.cos(OMEGA * t)
        return ((4.0 * s, 4.0 * c, h * 0.4 * t), (1.6 * c, -1.6 * s, h * 0.4), (-0.64 * s, -0.64 * c, 0.0))
    if mode == MANOEUVRE:
        if RP[b, KIND] == LISSAJOUS:
            return _lissajous3(RP, b, t, q0, n)
        return _legs3(RP, b, t, q0, n)
    return (q0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@njit(cache=True, _nrt=False, inline="always")
def agent_target3(i, q1s, offsets, n):
    """q_i* = q₁* + p_i − p₁ as a 3-tuple, for q₁* a 3-tuple and offsets [N, n] (zero third component for n = 2)."""
    off = (
        offsets[i, 0] - offsets[0, 0],
        offsets[i, 1] - offsets[0, 1],
        offsets[i, 2] - offsets[0, 2] if n == 3 else 0.0,
    )
    return vec3.add(q1s, off)


def agent_targets(q1s: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """q_i* = q₁* + p_i − p₁ for every agent: q₁* [..., n] and offsets [N, n] (or one set per episode,
    [B, N, n] with q₁* [B, n]) → [..., N, n].

    The same arithmetic as :func:`agent_target3` (q₁* + (p_i − p₁)), so the two agree bit for bit.
    """
    return q1s[..., None, :] + (offsets - offsets[..., :1, :])


def reference_params(reference) -> tuple[int, np.ndarray]:
    """(mode id, one episode's row of parameters [N_PARAMS]) of a scenario's reference, as the kernels read it.

    ``reference``: a :class:`etc_marl.scenario.schema.Reference`, None (formation only) or, for the paper's
    kind, its mode as a string ("velocity" / "position").
    """
    row = np.zeros(N_PARAMS)
    if reference is None:
        return FORMATION_ONLY, row
    if isinstance(reference, str):
        return MODE_ID[reference], row
    if reference.kind == "paper":
        return MODE_ID[reference.mode], row
    row[KIND] = KIND_ID[reference.kind]
    row[ANCHORED] = 1.0 if reference.mode == "velocity" else 0.0
    if reference.origin is not None:
        row[ORIGIN_X], row[ORIGIN_Y] = reference.origin
    if reference.kind == "lissajous":
        columns = {AX: "amplitude_x", AY: "amplitude_y", WX: "omega_x", WY: "omega_y", PHASE: "phase"}
    else:
        columns = {SPEED: "speed", LEG: "leg_duration", TURN_ANGLE: "turn_angle", TURN: "turn_duration"}
        columns[HEADING] = "heading"
    for col, name in columns.items():
        row[col] = float(getattr(reference, name))
    return MANOEUVRE, row


def reference_rows(reference, B: int) -> tuple[int, np.ndarray]:
    """(mode id, RP [B, N_PARAMS]): :func:`reference_params` with its row repeated for B episodes."""
    mode, row = reference_params(reference)
    # a writeable copy for every B: ascontiguousarray returns B = 1's broadcast view itself (read-only), a second
    # type for the compiled kernels, which then compiled twice (≈ 15 s each on a fresh install)
    return mode, np.repeat(np.asarray(row, dtype=np.float64)[None, :], B, axis=0)


@njit(cache=True)
def _reference_many(mode, RP, t, Q0, n, out):
    """out[b] = (q₁*(t_b), q̇₁*(t_b), q̈₁*(t_b)) from :func:`reference3`: t [B], RP [B, N_PARAMS], Q0 [B, n],
    out [B, 3, n]."""
    for b in range(t.shape[0]):
        pos, vel, acc = reference3(mode, RP, t[b], Q0, b, n)
        for k in range(n):
            out[b, 0, k] = pos[k]
            out[b, 1, k] = vel[k]
            out[b, 2, k] = acc[k]


def reference_batch(reference, t: np.ndarray, q1s0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q₁*(t_b), q̇₁*(t_b)) for per-episode times t [B] and starts q1s0 [B, n] → two arrays [B, n]
    (the kernel's own formulas, :func:`reference3`). ``reference`` as in :func:`reference_params`."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    q1s0 = np.ascontiguousarray(q1s0, dtype=np.float64)
    out = np.empty((t.shape[0], 3, q1s0.shape[1]))
    _reference_many(*reference_rows(reference, t.shape[0]), t, q1s0, q1s0.shape[1], out)
    return out[:, 0], out[:, 1]


def reference_trajectory(reference, t: np.ndarray, q1s0: np.ndarray) -> tuple[np.ndarray, ...]:
    """q₁*, q̇₁*, q̈₁* at times t [T] for one start q1s0 [n] → three arrays [T, n]. ``reference`` as in
    :func:`reference_params`."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    q1s0 = np.asarray(q1s0, dtype=np.float64)
    Q0 = np.ascontiguousarray(np.broadcast_to(q1s0, (t.shape[0], q1s0.shape[0])))
    out = np.empty((t.shape[0], 3, q1s0.shape[0]))
    _reference_many(*reference_rows(reference, t.shape[0]), t, Q0, q1s0.shape[0], out)
    return out[:, 0], out[:, 1], out[:, 2]
