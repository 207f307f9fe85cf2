"""Scenarios: the dataclasses that describe one simulated system and their validation.

A scenario file maps one to one onto these dataclasses::

    model = "DI"                 # "DI" (double integrator with Coriolis term, n = 2) | "SS" (surface ship, n = 3)
    estimator = "constant"       # "constant" (eqs. (38)–(39)) | "accurate"
    T = 2.0                      # episode length [s]
    dt = 0.01                    # slot length Δt [s]: one broadcast decision per agent per slot
    substeps = 4                 # RK4 steps per slot
    initial_positions = [[...], ...]   # N × n
    initial_velocities = [[...], ...]  # N × n, zeros by default
    offsets = [[...], ...]       # N × n, p_i: r*_ij = p_i − p_j (D1)
    K = [[...], ...]             # N × N spring coefficients, symmetric, zero diagonal, connected graph
    mismatch = 0.1               # θ̄_i(0) = θ_nominal ⊙ (1 + mismatch·Ξ_i), Ξ_i iid ±1 (0 for DI by default)
    theta_scale = [...]          # optional, N factors: agent i's true mass and inertia are θ_nominal's times
                                 # theta_scale[i] (D35; absent: every agent is θ_nominal, D4)
    allow_outside_theorem = false
    name = "custom"
    [gains]   kp, kg, ks [1 + kp(kM + 1)], k0 [0], b [1/kg], gamma [0], kM, kC [the model's],
              projection [false: θ̄ projected onto the A4 bounds when true]
    [trigger] eta, eta2 [7.5]
    [perturbation] dmax [0], frame ["earth" | "body"], process ["iid" | "gusts" | "ou"] (D30),
              calm [2.0 s], gust [0.5 s], calm_level [0.1] (gusts), tau [2.0 s], sigma [0.5] (ou),
              levels [absent: 1 for every agent]
    [channel] kind ["perfect" | "bernoulli" | "gilbert_elliott"] (D37), p_loss [0] (bernoulli),
              p_gb [0.05], p_bg [0.5], loss_good [0], loss_bad [1] (gilbert_elliott), delay [0 slots],
              delay_probs [absent: the delay is fixed], ack [false]   (absent: perfect, the paper's A6)
    [reference] kind = "paper" | "lissajous" | "legs", mode = "velocity" | "position"   (absent: formation only)
              lissajous (D31): amplitude_x [10], amplitude_y [5], omega_x [0.4], omega_y [0.8], phase [0]
              legs (D31): speed [4], leg_duration [2], turn_angle [π/2], turn_duration [1], heading [0]
              origin [0, 0] (lissajous and legs in position mode only)

Accepted ranges. Everything outside is refused with a :class:`ScenarioError` that names the field, the value
and the range. The ranges are wide around the paper's values (gains up to 209.8, η and D_max up to 50,
positions within 5 m) and are chosen so that every accepted scenario simulates with finite numbers: with the
state held inside the simulator's divergence bound (``etc_marl.core.simulator.DEFAULT_BOUND`` = 1e6, beyond
which an episode is flagged ``diverged`` and put back to its start-of-slot state), Theorem 1's sides and P
stay below ~1e100 (measured: 1.6e98 with every state entry at ±1e6, N = 1024 on a complete graph and every
gain at its maximum), far from float64's 1.8e308, and the perturbation's draws stay finite. (A simulator
built with a larger ``bound`` gives up that guarantee.)

========================================  ======================================================================
field                                     accepted
========================================  ======================================================================
model, estimator                          the strings listed above
T                                         a number in (0, 1e5] s
dt                                        a number in [1e-6, 10] s
T/dt (the number of slots)                a whole number from 2 to 1 000 000 (an episode has
                                          T/dt − 1 ≥ 1 broadcast decisions after the one at t = 0)
substeps                                  an integer from 1 to 1000
N (rows of initial_positions)             from 2 to 1024 agents
initial_positions, initial_velocities,    N × n numbers in [−1e4, 1e4] (m, m/s; rad for the ship's heading),
offsets                                   well inside the divergence bound; no booleans or strings
K                                         N × N, each entry 0 or in [1e-6, 1e6]; symmetric, zero diagonal,
                                          connected
gains.kp, kg, ks, b, kM                   numbers in [1e-6, 1e6] (the defaults ks = 1 + kp(kM + 1) and
                                          b = 1/kg too); Theorem 1: ks ≥ 1 + kp(kM + 1), b < ks/(ks kp + kg)
                                          unless allow_outside_theorem = true
gains.k0                                  0 without a reference, else a number in [1e-6, 1e6]
gains.kC, gains.gamma                     numbers in [0, 1e6]
gains.projection, allow_outside_theorem   true or false
trigger.eta                               a number in [0, 1e6]
trigger.eta2                              a number in (0, 1e6]
perturbation.dmax                         a number in [0, 1e6]
perturbation.frame                        "earth", or "body" for the ship
perturbation.process                      "iid" (D6's uniform draw), "gusts" or "ou" (D30)
perturbation.calm, perturbation.gust      mean durations of a calm and of a gust, numbers in (0, 1e5] s (the
                                          chain switches with probability Δt/mean per slot, so a mean below Δt
                                          switches every slot)
perturbation.calm_level                   a number in [0, 1]: the level in a calm, as a fraction of D_max
perturbation.tau                          the OU time constant, a number in (0, 1e5] s
perturbation.sigma                        a number in [0, 10]: the OU standard deviation per component, as a
                                          fraction of D_max/√3 (clipped to ±D_max/√3, so ‖d_i‖ ≤ D_max)
perturbation.levels                       absent, or N numbers in [0, 1]: agent i's D_max is levels[i]·D_max
channel.kind                              "perfect" (no loss, A6), "bernoulli" or "gilbert_elliott" (D37)
channel.p_loss                            a number in [0, 1]: each delivery lost independently (bernoulli)
channel.p_gb, channel.p_bg                numbers in [0, 1]: per-slot probabilities good → bad, bad → good of a
                                          directed link's two-state chain (gilbert_elliott)
channel.loss_good, channel.loss_bad       numbers in [0, 1]: the loss probability in each state
channel.delay                             an integer from 0 to 64 slots (fixed, or the least delay)
channel.delay_probs                       absent, or 1 to 16 numbers in [0, 1] summing to 1: a message's delay
                                          is delay + k with probability delay_probs[k] (delivered in order)
channel.ack                               true or false: senders learn one slot later who received (D40)
reference.kind, reference.mode            the strings listed above; a manoeuvre's fields only with its kind
reference.amplitude_x, amplitude_y        numbers in [1e-6, 1000] m
reference.omega_x, omega_y                numbers in [1e-6, 10] rad/s
reference.phase, turn_angle, heading      numbers in [−π, π] rad
reference.speed                           a number in [1e-6, 100] m/s
reference.leg_duration                    a number in [0, 1e5] s
reference.turn_duration                   a number in [1e-3, 1e5] s
reference.origin                          [x, y], numbers in [−1e4, 1e4] m; position mode only
reference (the ship on a lissajous)       a speed ≥ 5 % of its peak on [0, T] (its heading follows the
                                          velocity, D31)
mismatch                                  a number in [0, 1)
theta_scale                               absent, or N numbers in [0.9, 1.1] (A4's bounds θ_nominal(1 ∓ 0.1), D3,
                                          which Theorem 1 assumes the true θ_i lies in); they multiply the mass
                                          and inertia entries of θ (DI: θ₁; ship: M_b and its C_b, D35). The
                                          defaults of gains.kM (and the ship's kC) grow with the heaviest
                                          agent, max(1, max_i theta_scale[i]) times the model's; a smaller
                                          kM or kC is refused unless allow_outside_theorem = true
name                                      a string
========================================  ======================================================================

The lower bound 1e-6 on the positive gains keeps kg/b and Theorem 1's ξ = N/(kg c₃)(…) finite; numbers are
read as float64, so an integer such as 10**400 is refused rather than overflowing. The dataclasses validate
themselves (``__post_init__``): ``Scenario(...)`` built directly is checked exactly like a file, and resolves
the model-dependent defaults (kM, kC, ks, mismatch) itself. :meth:`Scenario.from_dict` only parses the
file's structure (unknown keys are errors, with a "did you mean" for typos) and constructs.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import reprlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LIMITS",
    "MODEL_BOUNDS",
    "MODEL_DIMS",
    "Gains",
    "Channel",
    "Perturbation",
    "Reference",
    "Scenario",
    "ScenarioError",
    "Trigger",
]

MODEL_DIMS = {"DI": 2, "SS": 3}
#: k_M, k_C printed in the paper's "Simulation results" for each model.
MODEL_BOUNDS = {"DI": (1.0, 0.1), "SS": (33.8, 43.96)}
#: A4's relative bound on the true θ (D3; etc_marl.core.triggering.THETA_BOUND, which a test keeps equal): a
#: theta_scale factor lies in [1 − THETA_SCALE_BOUND, 1 + THETA_SCALE_BOUND].
THETA_SCALE_BOUND = 0.1
#: Whether the model's C(q, q̇) bound k_C grows with the mass (D35): the ship's C_b is built from M_b's
#: entries; the DI's C = θ₂‖q̇‖I is a drag that does not.
_KC_SCALES_WITH_MASS = {"DI": False, "SS": True}
#: Relative slack when comparing gains against Theorem 1's bounds: the paper's own k_s sits exactly on
#: the bound, and a value written in a file (209.8) differs from 1 + 6·34.8 in the last bit.
_BOUND_RTOL = 1e-9

# The accepted ranges of the module docstring (keep the two in step).
MAX_T = 1e5
MIN_DT, MAX_DT = 1e-6, 10.0
MIN_SLOTS, MAX_SLOTS = 2, 1_000_000
MAX_SUBSTEPS = 1000
MAX_AGENTS = 1024
#: |q(0)|, |q̇(0)|, |p_i| bound: two orders of magnitude inside the simulator's divergence bound 1e6.
MAX_STATE = 1e4
#: Positive gains, K's non-zero entries and k0 > 0 lie in [GAIN_MIN, GAIN_MAX]; η, D_max, kC, γ in [0, GAIN_MAX].
GAIN_MIN, GAIN_MAX = 1e-6, 1e6
#: perturbation.process values (etc_marl.core.disturbances.PROCESSES) and the bound on perturbation.sigma.
#: reference.kind; a manoeuvre's fields and their defaults (D31: the default figure eight and legs fly at the
#: paper's 4 m/s peak speed).
REFERENCE_KINDS = ("paper", "lissajous", "legs")
REFERENCE_DEFAULTS = {
    "lissajous": {"amplitude_x": 10.0, "amplitude_y": 5.0, "omega_x": 0.4, "omega_y": 0.8, "phase": 0.0},
    "legs": {"speed": 4.0, "leg_duration": 2.0, "turn_angle": math.pi / 2, "turn_duration": 1.0, "heading": 0.0},
}
_REFERENCE_FIELDS = ("amplitude_x", "amplitude_y", "omega_x", "omega_y", "phase")
_REFERENCE_FIELDS += ("speed", "leg_duration", "turn_angle", "turn_duration", "heading")
MAX_AMPLITUDE, MAX_OMEGA, MAX_SPEED, MIN_TURN_DURATION = 1e3, 10.0, 100.0, 1e-3
_PI = (-math.pi, math.pi, " rad")
_REFERENCE_RANGES = {
    "amplitude_x": (GAIN_MIN, MAX_AMPLITUDE, " m"),
    "amplitude_y": (GAIN_MIN, MAX_AMPLITUDE, " m"),
    "omega_x": (GAIN_MIN, MAX_OMEGA, " rad/s"),
    "omega_y": (GAIN_MIN, MAX_OMEGA, " rad/s"),
    "phase": _PI,
    "speed": (GAIN_MIN, MAX_SPEED, " m/s"),
    "leg_duration": (0.0, MAX_T, " s"),
    "turn_angle": _PI,
    "turn_duration": (MIN_TURN_DURATION, MAX_T, " s (a shorter turn is a corner: q̈* unbounded)"),
    "heading": _PI,
}
#: A Lissajous reference for the ship keeps its speed above this fraction of its peak (Reference.check_horizon).
LISSAJOUS_MIN_SPEED = 0.05
PERTURBATION_PROCESSES = ("iid", "gusts", "ou")
#: channel.kind values (etc_marl.core.channel), the largest fixed delay and the longest delay distribution.
CHANNEL_KINDS = ("perfect", "bernoulli", "gilbert_elliott")
MAX_DELAY, MAX_DELAY_PROBS = 64, 16
MAX_SIGMA = 10.0
#: The ranges as one mapping, for documentation and tests.
LIMITS = {
    "T": MAX_T,
    "dt": (MIN_DT, MAX_DT),
    "slots": (MIN_SLOTS, MAX_SLOTS),
    "substeps": MAX_SUBSTEPS,
    "N": MAX_AGENTS,
    "state": MAX_STATE,
    "gain": (GAIN_MIN, GAIN_MAX),
}


class ScenarioError(ValueError):
    """An invalid scenario: the message names the field, the value and what was expected."""

    def __init__(self, field_name: str, value: Any, expected: str):
        self.field = field_name
        self.value = value
        self.expected = expected
        super().__init__(f"scenario field '{field_name}': got {_short(value)}, expected {expected}")


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 8
_REPR.maxstring, _REPR.maxlong, _REPR.maxother = 80, 40, 80


def _short(value: Any) -> str:
    """A bounded repr: nested 10⁵ deep, a 10⁴-digit integer or a 10⁶-entry matrix still give a short text."""
    try:
        text = _REPR.repr(value)
    except Exception:  # noqa: BLE001 — a repr that fails (e.g. > 4300 digits) must not hide the real error
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 120 else text[:117] + "..."


def _fmt(x: float) -> str:
    return f"{x:g}"


# ---------------------------------------------------------------------------------------------------
# Field checks (shared by the dataclasses)
# ---------------------------------------------------------------------------------------------------
def _is_number(value: Any) -> bool:
    return not isinstance(value, bool | np.bool_) and isinstance(value, int | float | np.integer | np.floating)


def _number(
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    zero: bool = False,
    note: str = "",
) -> float:
    """``value`` as a float in [lo, hi] (ends open when asked; 0 also accepted when ``zero``)."""
    rng = f"{'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
    expected = f"0 or a number in {rng}" if zero else f"a number in {rng}"
    expected += note
    if not _is_number(value):
        raise ScenarioError(name, value, expected)
    try:
        x = float(value)
    except OverflowError:  # an int beyond float64 (10**400)
        raise ScenarioError(name, value, expected) from None
    if zero and x == 0.0:
        return 0.0
    if not (math.isfinite(x) and (lo < x if lo_open else lo <= x) and (x < hi if hi_open else x <= hi)):
        raise ScenarioError(name, value, expected)
    return x


def _integer(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer) or not lo <= value <= hi:
        raise ScenarioError(name, value, f"an integer from {lo} to {hi}")
    return int(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ScenarioError(name, value, "true or false")
    return bool(value)


def _choice(name: str, value: Any, allowed: tuple[str, ...], expected: str | None = None) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ScenarioError(name, value, expected or " or ".join(repr(a) for a in allowed))
    return value


def _fmt_shape(rows: int | None, cols: int) -> str:
    return f"{'N' if rows is None else rows}×{cols}"


def _matrix(
    name: str, value: Any, rows: int | None, cols: int, *, bound: float | None = None, max_rows: int | None = None
) -> tuple[tuple[float, ...], ...]:
    """A rows × cols matrix (rows None: any count up to ``max_rows``) as a tuple of float tuples.

    Rows are lists/tuples or 1-D numeric numpy arrays; entries numbers (not booleans or strings, which numpy
    would silently convert) with |x| ≤ ``bound`` when given, or 0 / in [GAIN_MIN, GAIN_MAX] for K.
    """
    shape = _fmt_shape(rows, cols)
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ScenarioError(name, value, f"a {shape} matrix of numbers, got a {value.dtype} array")
        value = value.tolist()
    if not isinstance(value, list | tuple):
        raise ScenarioError(name, value, f"a {shape} matrix (a list of rows)")
    if rows is not None and len(value) != rows:
        raise ScenarioError(name, value, f"a matrix of shape {shape}, got {len(value)} rows")
    if max_rows is not None and not 2 <= len(value) <= max_rows:
        raise ScenarioError(name, value, f"from 2 to {max_rows} agents (rows), got {len(value)}")
    if bound is None:
        entry = f"0 or a number in [{_fmt(GAIN_MIN)}, {_fmt(GAIN_MAX)}]"
    else:
        entry = f"a number in [{_fmt(-bound)}, {_fmt(bound)}]"
    out = []
    for i, row in enumerate(value):
        if isinstance(row, np.ndarray) and row.ndim == 1 and row.dtype.kind in "iuf":
            row = row.tolist()
        if not isinstance(row, list | tuple):
            raise ScenarioError(name, value, f"a matrix of shape {shape}, got row {i} = {_short(row)}")
        if len(row) != cols:
            raise ScenarioError(
                name,
                value,
                f"a matrix of shape {shape}, got shape ({len(value)}, {len(row)}) (row {i} has {len(row)} entries)",
            )
        fast = _fast_row(row, bound)
        if fast is not None:
            out.append(fast)
            continue
        vals = []
        for j, x in enumerate(row):
            ok = _is_number(x)
            if ok:
                try:
                    x = float(x)
                except OverflowError:
                    ok = False
            if ok and bound is None:
                ok = x == 0.0 or GAIN_MIN <= x <= GAIN_MAX
            elif ok:
                ok = -bound <= x <= bound  # False for NaN
            if not ok:
                raise ScenarioError(name, row[j], f"each entry {entry} ({name}[{i}][{j}]; no booleans or strings)")
            vals.append(x + 0.0)  # -0.0 → 0.0: equal matrices hash alike
        out.append(tuple(vals))
    return tuple(out)


def _fast_row(row: list | tuple, bound: float | None) -> tuple[float, ...] | None:
    """The row as floats when every entry is a plain in-range float or int (a 1024-agent K has 10⁶ entries);
    None sends the row through the entry-by-entry check, which names the offending entry."""
    if not all(type(x) is float or type(x) is int for x in row):  # exact types: bool, str, numpy go the long way
        return None
    try:
        arr = np.array(row, dtype=np.float64)
    except OverflowError:
        return None
    if bound is None:
        ok = np.all((arr == 0.0) | ((arr >= GAIN_MIN) & (arr <= GAIN_MAX)))
    else:
        ok = np.all(np.abs(arr) <= bound)  # False for NaN
    return tuple((arr + 0.0).tolist()) if ok else None


def _check_graph(K: np.ndarray) -> None:
    asym = np.abs(K - K.T)
    if asym.max() > 1e-12 * max(1.0, np.abs(K).max()):
        i, j = np.unravel_index(np.argmax(asym), K.shape)
        raise ScenarioError(
            "K", K.tolist(), f"a symmetric matrix (K[{i}][{j}] = {K[i, j]} but K[{j}][{i}] = {K[j, i]})"
        )
    if np.any(np.diag(K) != 0.0):
        i = int(np.flatnonzero(np.diag(K))[0])
        raise ScenarioError("K", K.tolist(), f"a zero diagonal (K[{i}][{i}] = {K[i, i]})")
    N = K.shape[0]
    seen = {0}
    frontier = [0]
    while frontier:
        i = frontier.pop()
        for j in np.flatnonzero(K[i]):
            if int(j) not in seen:
                seen.add(int(j))
                frontier.append(int(j))
    if len(seen) != N:
        missing = sorted(set(range(N)) - seen)
        raise ScenarioError("K", K.tolist(), f"a connected graph (agents {missing} are not reachable from agent 0)")


def _theta_scale(value: Any, N: int) -> tuple[float, ...]:
    """theta_scale as N floats in A4's [1 − THETA_SCALE_BOUND, 1 + THETA_SCALE_BOUND] (D3, D35)."""
    lo, hi = 1.0 - THETA_SCALE_BOUND, 1.0 + THETA_SCALE_BOUND
    expected = (
        f"{N} factors in [{_fmt(lo)}, {_fmt(hi)}], one per agent (the true θ_i within A4's bounds "
        f"θ_nominal(1 ∓ {_fmt(THETA_SCALE_BOUND)}), D3, D35)"
    )
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, list | tuple) or len(value) != N:
        raise ScenarioError("theta_scale", value, expected)
    return tuple(_number(f"theta_scale[{i}]", x, lo, hi, note=f" ({expected})") for i, x in enumerate(value))


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)  # frozen dataclasses: normalised values are written once, here


# ---------------------------------------------------------------------------------------------------
# The dataclasses
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Gains:
    """Control and triggering gains (eq. (19), Theorem 1).

    ``kM``, ``kC`` and ``ks`` may be left None: the Scenario resolves them from its model. ``b`` defaults to
    1/kg as in the paper.
    """

    kp: float
    kg: float
    ks: float | None = None  # default 1 + kp(kM + 1), Theorem 1's lower bound (resolved by the Scenario)
    k0: float = 0.0
    b: float | None = None  # default 1/kg as in the paper
    gamma: float = 0.0  # Γ_i = γ I (D2: not given by the paper, adaptation off by default)
    kM: float | None = None
    kC: float | None = None
    # Project θ̄ onto the A4 box [θ_min, θ_max] (the standard projection of adaptive control): off in the
    # paper's presets, which stay bit-identical; on, it keeps the ship's adaptation from diverging for γ > 0.
    projection: bool = False

    def __post_init__(self) -> None:
        pos = {"lo": GAIN_MIN, "hi": GAIN_MAX}
        kp = _number("gains.kp", self.kp, **pos)
        kg = _number("gains.kg", self.kg, **pos)
        _set(self, "kp", kp)
        _set(self, "kg", kg)
        for key in ("ks", "kM"):
            if getattr(self, key) is not None:
                _set(self, key, _number(f"gains.{key}", getattr(self, key), **pos))
        if self.b is None:
            _set(self, "b", _number("gains.b", 1.0 / kg, **pos, note=" (the default b = 1/kg)"))
        else:
            _set(self, "b", _number("gains.b", self.b, **pos))
        _set(self, "k0", _number("gains.k0", self.k0, **pos, zero=True))
        _set(self, "gamma", _number("gains.gamma", self.gamma, 0.0, GAIN_MAX))
        if self.kC is not None:
            _set(self, "kC", _number("gains.kC", self.kC, 0.0, GAIN_MAX))
        _set(self, "projection", _flag("gains.projection", self.projection))


@dataclass(frozen=True)
class Trigger:
    """Theorem 1's design parameters η ≥ 0 and η₂ > 0."""

    eta: float
    eta2: float = 7.5

    def __post_init__(self) -> None:
        _set(self, "eta", _number("trigger.eta", self.eta, 0.0, GAIN_MAX))
        _set(self, "eta2", _number("trigger.eta2", self.eta2, 0.0, GAIN_MAX, lo_open=True))


@dataclass(frozen=True)
class Perturbation:
    """d_i, bounded by D_max (A5), held over each slot and counter-based (D30: slot k's value depends on the
    seed, the agent and k only). ``process``: "iid" (the paper's draw, D6: components iid U(−D_max/√3,
    D_max/√3)), "gusts" (calm ⇄ gust Markov chain with mean durations ``calm``, ``gust`` [s]; iid at
    ``calm_level``·D_max in a calm, at D_max in a gust) or "ou" (Ornstein–Uhlenbeck with time constant ``tau``
    [s] and stationary standard deviation ``sigma``·D_max/√3 per component, clipped to ±D_max/√3). ``levels``:
    optional factors in [0, 1], one per agent, multiplying D_max (the Scenario checks there are N).
    """

    dmax: float = 0.0
    frame: str = "earth"
    process: str = "iid"
    calm: float = 2.0
    gust: float = 0.5
    calm_level: float = 0.1
    tau: float = 2.0
    sigma: float = 0.5
    levels: tuple | None = None

    def __post_init__(self) -> None:
        _set(self, "dmax", _number("perturbation.dmax", self.dmax, 0.0, GAIN_MAX))
        _choice("perturbation.frame", self.frame, ("earth", "body"))
        _choice("perturbation.process", self.process, PERTURBATION_PROCESSES)
        for key in ("calm", "gust", "tau"):
            _set(self, key, _number(f"perturbation.{key}", getattr(self, key), 0.0, MAX_T, lo_open=True, note=" s"))
        _set(self, "calm_level", _number("perturbation.calm_level", self.calm_level, 0.0, 1.0))
        _set(self, "sigma", _number("perturbation.sigma", self.sigma, 0.0, MAX_SIGMA))
        if self.levels is not None:
            levels = self.levels.tolist() if isinstance(self.levels, np.ndarray) else self.levels
            if not isinstance(levels, list | tuple) or not 2 <= len(levels) <= MAX_AGENTS:
                raise ScenarioError("perturbation.levels", self.levels, "a list of N factors in [0, 1], one per agent")
            _set(
                self,
                "levels",
                tuple(_number(f"perturbation.levels[{i}]", x, 0.0, 1.0) for i, x in enumerate(levels)),
            )

    def to_dict(self) -> dict:
        """``dmax``, ``frame`` and the fields that differ from their defaults (the sidecars of the shipped
        policies were written before the processes existed and are compared against Scenario.to_dict)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("dmax", "frame") or value != f.default:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class Channel:
    """The radio between agents (D37). ``kind``: "perfect" (every message delivered at once: the paper's A6,
    the default), "bernoulli" (each delivery on each directed link (sender j → receiver i) lost independently
    with probability ``p_loss``) or "gilbert_elliott" (each directed link a two-state Markov chain, good → bad
    with probability ``p_gb`` per slot and bad → good with ``p_bg``, a delivery lost with probability
    ``loss_good`` or ``loss_bad`` in the state of its slot: bursty loss). ``delay``: the slots a message takes
    (fixed), or the least delay when ``delay_probs`` gives a message's extra delay k with probability
    ``delay_probs[k]``; messages on a link are delivered in the order they were sent. ``ack``: the sender
    learns one slot later which neighbours received its last message (an observation field, D40).

    A perfect channel with no delay keeps one estimate of agent j shared by all its neighbours (eq. (35));
    anything else keeps one estimate per directed edge (D38).
    """

    kind: str = "perfect"
    p_loss: float = 0.0
    p_gb: float = 0.05
    p_bg: float = 0.5
    loss_good: float = 0.0
    loss_bad: float = 1.0
    delay: int = 0
    delay_probs: tuple | None = None
    ack: bool = False

    def __post_init__(self) -> None:
        _choice("channel.kind", self.kind, CHANNEL_KINDS)
        for key in ("p_loss", "p_gb", "p_bg", "loss_good", "loss_bad"):
            _set(self, key, _number(f"channel.{key}", getattr(self, key), 0.0, 1.0, note=" (a probability)"))
        if self.kind != "bernoulli" and self.p_loss != 0.0:
            raise ScenarioError("channel.p_loss", self.p_loss, f"0 unless kind = 'bernoulli' (kind is {self.kind!r})")
        _set(self, "delay", _integer("channel.delay", self.delay, 0, MAX_DELAY))
        _set(self, "ack", _flag("channel.ack", self.ack))
        if self.delay_probs is not None:
            probs = self.delay_probs.tolist() if isinstance(self.delay_probs, np.ndarray) else self.delay_probs
            expected = f"a list of 1 to {MAX_DELAY_PROBS} probabilities summing to 1 (of delay + 0, + 1, ...)"
            if not isinstance(probs, list | tuple) or not 1 <= len(probs) <= MAX_DELAY_PROBS:
                raise ScenarioError("channel.delay_probs", self.delay_probs, expected)
            probs = tuple(_number(f"channel.delay_probs[{k}]", x, 0.0, 1.0) for k, x in enumerate(probs))
            if abs(math.fsum(probs) - 1.0) > 1e-9:
                raise ScenarioError("channel.delay_probs", list(probs), f"{expected}; they sum to {math.fsum(probs):g}")
            if self.delay + len(probs) - 1 > MAX_DELAY:
                raise ScenarioError(
                    "channel.delay_probs", list(probs), f"delay + {len(probs) - 1} <= {MAX_DELAY} slots"
                )
            _set(self, "delay_probs", probs)

    @property
    def ideal(self) -> bool:
        """No loss and no delay: the paper's A6, under which one shared estimate per agent is exact (eq. (35))."""
        return self.kind == "perfect" and self.delay == 0 and self.max_extra_delay == 0

    @property
    def max_extra_delay(self) -> int:
        """The largest k a message's delay can exceed ``delay`` by (0 for a fixed delay)."""
        return 0 if self.delay_probs is None else len(self.delay_probs) - 1

    def loss_rate(self) -> float:
        """The long-run fraction of deliveries lost: p_loss, or the Gilbert–Elliott chain's stationary mix
        (π_bad = p_gb / (p_gb + p_bg); the good state when the chain never moves)."""
        if self.kind == "perfect":
            return 0.0
        if self.kind == "bernoulli":
            return self.p_loss
        s = self.p_gb + self.p_bg
        pi_bad = 0.0 if s == 0.0 else self.p_gb / s
        return (1.0 - pi_bad) * self.loss_good + pi_bad * self.loss_bad

    def to_dict(self) -> dict:
        """The fields that differ from their defaults (``kind`` always)."""
        out: dict[str, Any] = {"kind": self.kind}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name != "kind" and value != f.default:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class Reference:
    """The reference q₁*(t) (``etc_marl.core.reference``): the paper's circle, or a manoeuvre (D31).

    ``kind="paper"``: ``mode="velocity"`` reads the printed vector as q̇₁*(t) (D7); it takes no other field.
    ``kind="lissajous"``: q₁*(t) = c + [A_x sin(ω_x t + φ), A_y sin(ω_y t)], the ship's heading along q̇₁*.
    ``kind="legs"``: legs of ``leg_duration`` at ``speed`` joined by constant-rate turns of ``turn_angle``
    (positive: to the left) over ``turn_duration``, the first leg along ``heading``.
    For both manoeuvres ``mode="velocity"`` starts q₁* at q₁(0), ``mode="position"`` at ``origin`` (D31).
    A manoeuvre's fields left None take the defaults of :data:`REFERENCE_DEFAULTS`; the fields of the other
    kinds must stay None (so ``to_dict`` leaves them out, and the paper's tables are unchanged).
    """

    kind: str = "paper"
    mode: str = "velocity"
    amplitude_x: float | None = None  # A_x [m]
    amplitude_y: float | None = None  # A_y [m]
    omega_x: float | None = None  # ω_x [rad/s]
    omega_y: float | None = None  # ω_y [rad/s]
    phase: float | None = None  # φ [rad]
    speed: float | None = None  # v [m/s]
    leg_duration: float | None = None  # [s]
    turn_angle: float | None = None  # Δψ [rad]
    turn_duration: float | None = None  # [s]
    heading: float | None = None  # course of the first leg [rad]
    origin: tuple | None = None  # [x, y] of q₁*(0) (legs) or of the centre c (lissajous), position mode only

    def __post_init__(self) -> None:
        _choice("reference.kind", self.kind, REFERENCE_KINDS)
        _choice("reference.mode", self.mode, ("velocity", "position"))
        params = REFERENCE_DEFAULTS.get(self.kind, {})
        for name in _REFERENCE_FIELDS:
            value = getattr(self, name)
            if name not in params:
                if value is not None:
                    kinds = [k for k, table in REFERENCE_DEFAULTS.items() if name in table]
                    raise ScenarioError(
                        f"reference.{name}", value, f"no value for kind '{self.kind}' (a field of kind {kinds[0]!r})"
                    )
                continue
            lo, hi, note = _REFERENCE_RANGES[name]
            _set(self, name, _number(f"reference.{name}", params[name] if value is None else value, lo, hi, note=note))
        if self.origin is not None and (self.kind == "paper" or self.mode != "position"):
            raise ScenarioError(
                "reference.origin", self.origin, "no origin unless kind is 'lissajous' or 'legs' and mode 'position'"
            )
        if self.kind != "paper" and self.mode == "position":
            origin = (0.0, 0.0) if self.origin is None else self.origin
            if isinstance(origin, np.ndarray):
                origin = origin.tolist()
            if not isinstance(origin, list | tuple) or len(origin) != 2:
                raise ScenarioError(
                    "reference.origin", origin, f"[x, y]: two numbers in [-{MAX_STATE:g}, {MAX_STATE:g}] m"
                )
            bound = {"lo": -MAX_STATE, "hi": MAX_STATE, "note": " m"}
            _set(
                self, "origin", tuple(_number(f"reference.origin[{i}]", x, **bound) + 0.0 for i, x in enumerate(origin))
            )

    def check_horizon(self, model: str, T: float) -> None:
        """For the ship on a Lissajous reference: its heading follows the velocity, whose turn rate
        ψ̇* = (ẋÿ − ẏẍ)/‖q̇*‖² grows without bound where the speed vanishes, so the speed must stay above
        ``LISSAJOUS_MIN_SPEED`` of its peak √((A_xω_x)² + (A_yω_y)²) on [0, T]. It is checked at the instants
        where ẋ* or ẏ* vanishes (a slow point has both small), as far as 2·10⁶ of them."""
        if model != "SS" or self.kind != "lissajous":
            return
        a, b = self.amplitude_x * self.omega_x, self.amplitude_y * self.omega_y
        wx, wy, ph = self.omega_x, self.omega_y, self.phase
        mx = np.arange(-1, min(math.floor((wx * T + ph) / math.pi + 1.5), 2_000_000) + 1)
        my = np.arange(min(math.floor(wy * T / math.pi + 0.5), 2_000_000) + 1)
        t = np.concatenate([[0.0, T], ((mx + 0.5) * math.pi - ph) / wx, (my + 0.5) * math.pi / wy])
        t = t[(t >= 0.0) & (t <= T)]
        speed = np.hypot(a * np.cos(wx * t + ph), b * np.cos(wy * t))
        k = int(np.argmin(speed))
        floor = LISSAJOUS_MIN_SPEED * math.hypot(a, b)
        if speed[k] < floor:
            raise ScenarioError(
                "reference",
                dataclasses.asdict(self),
                f"a Lissajous reference the ship can follow heading along its velocity: speed >= "
                f"{LISSAJOUS_MIN_SPEED:g} of its peak ({floor:.4g} m/s) on [0, T = {T:g}] s, got {speed[k]:.4g} m/s "
                f"at t = {t[k]:.4g} s",
            )


@dataclass(frozen=True)
class Scenario:
    """One system: model, formation, graph, gains, reference, perturbation and horizon.

    Validated on construction (the ranges of the module docstring). Matrices are stored as tuples of float
    tuples so that a Scenario is hashable and compares by value; :meth:`array` gives them as numpy arrays.
    Model-dependent defaults (gains kM, kC, ks; mismatch; zero initial velocities) are resolved here.
    """

    model: str
    estimator: str
    T: float
    initial_positions: tuple
    offsets: tuple
    K: tuple
    gains: Gains
    trigger: Trigger
    dt: float = 0.01
    substeps: int = 4
    initial_velocities: tuple | None = None
    perturbation: Perturbation = field(default_factory=Perturbation)
    channel: Channel = field(default_factory=Channel)
    mismatch: float | None = None
    reference: Reference | None = None
    allow_outside_theorem: bool = False
    name: str = "custom"
    theta_scale: tuple | None = None  # agent i's mass/inertia factor (D35); None: θ_nominal for every agent (D4)

    def __post_init__(self) -> None:
        model = _choice("model", self.model, tuple(MODEL_DIMS), f"one of {sorted(MODEL_DIMS)}")
        n = MODEL_DIMS[model]
        _choice("estimator", self.estimator, ("accurate", "constant"))
        self._check_horizon()
        _set(self, "substeps", _integer("substeps", self.substeps, 1, MAX_SUBSTEPS))

        q0 = _matrix("initial_positions", self.initial_positions, None, n, bound=MAX_STATE, max_rows=MAX_AGENTS)
        N = len(q0)
        qd0 = self.initial_velocities
        qd0 = ((0.0,) * n,) * N if qd0 is None else _matrix("initial_velocities", qd0, N, n, bound=MAX_STATE)
        offsets = _matrix("offsets", self.offsets, N, n, bound=MAX_STATE)
        K = _matrix("K", self.K, N, N)
        _check_graph(np.array(K))
        for key, value in (("initial_positions", q0), ("initial_velocities", qd0), ("offsets", offsets), ("K", K)):
            _set(self, key, value)

        allow = _flag("allow_outside_theorem", self.allow_outside_theorem)
        _set(self, "allow_outside_theorem", allow)
        if self.theta_scale is not None:
            _set(self, "theta_scale", _theta_scale(self.theta_scale, N))
        _set(self, "gains", self._resolve_gains(allow))
        for key, cls in (("trigger", Trigger), ("perturbation", Perturbation), ("channel", Channel)):
            if not isinstance(getattr(self, key), cls):
                raise ScenarioError(key, getattr(self, key), f"a {cls.__name__} (Scenario.from_dict reads a table)")
        if self.perturbation.frame == "body" and model != "SS":
            raise ScenarioError(
                "perturbation.frame", "body", "'earth' for the DI model (only the ship has a body frame)"
            )
        levels = self.perturbation.levels
        if levels is not None and len(levels) != N:
            raise ScenarioError("perturbation.levels", list(levels), f"{N} factors in [0, 1], one per agent")
        mismatch = (0.1 if model == "SS" else 0.0) if self.mismatch is None else self.mismatch
        _set(
            self,
            "mismatch",
            _number("mismatch", mismatch, 0.0, 1.0, hi_open=True, note=" (θ̄(0) = θ(1 + level·Ξ) must keep its sign)"),
        )

        if self.reference is not None and not isinstance(self.reference, Reference):
            raise ScenarioError("reference", self.reference, "a Reference or None (Scenario.from_dict reads a table)")
        if self.reference is not None:
            self.reference.check_horizon(model, self.T)
        k0 = self.gains.k0
        if self.reference is not None and k0 <= 0.0:
            raise ScenarioError("gains.k0", k0, "k0 > 0 when a reference is tracked (k0 = 0 means formation only)")
        if self.reference is None and k0 != 0.0:
            # The paper: "When no reference trajectory is considered, k0 = 0" — ε_i needs a q_i*.
            raise ScenarioError("gains.k0", k0, "k0 = 0 without a reference (add a [reference] table to track one)")
        if not isinstance(self.name, str):
            raise ScenarioError("name", self.name, "a string")

    def _check_horizon(self) -> None:
        T = _number("T", self.T, 0.0, MAX_T, lo_open=True, note=" s")
        dt = _number("dt", self.dt, MIN_DT, MAX_DT, note=" s")
        slots = T / dt  # ≤ 1e11: finite, so round() cannot overflow
        if abs(slots - round(slots)) > 1e-9 * max(1.0, slots):
            raise ScenarioError("T", T, f"a whole number of slots dt={dt} (T/dt = {slots:.6g})")
        if not MIN_SLOTS <= round(slots) <= MAX_SLOTS:
            raise ScenarioError("T", T, f"from {MIN_SLOTS} to {MAX_SLOTS} slots of dt = {dt} s (T/dt = {slots:.6g})")
        _set(self, "T", T)
        _set(self, "dt", dt)

    def _resolve_gains(self, allow: bool) -> Gains:
        g = self.gains
        if not isinstance(g, Gains):
            raise ScenarioError("gains", g, "a Gains (Scenario.from_dict reads a table)")
        kM_default, kC_default = MODEL_BOUNDS[self.model]
        # Theorem 1 bounds ‖M_i‖ ≤ k_M and ‖C_i‖ ≤ k_C‖q̇‖ for every agent: the model's bounds are the nominal
        # agent's, and a heavier one (theta_scale > 1) scales them (D35)
        heaviest = 1.0 if self.theta_scale is None else max(1.0, *self.theta_scale)
        kM_need = kM_default * heaviest
        kC_need = kC_default * heaviest if _KC_SCALES_WITH_MASS[self.model] else kC_default
        kM = kM_need if g.kM is None else g.kM
        kC = kC_need if g.kC is None else g.kC
        if heaviest > 1.0 and not allow:
            for key, value, need in (("kM", kM, kM_need), ("kC", kC, kC_need)):
                if value < need * (1 - _BOUND_RTOL):
                    raise ScenarioError(
                        f"gains.{key}",
                        value,
                        f"{key} >= {need:.6g}, the model's bound times the heaviest agent's theta_scale "
                        f"{heaviest:g} (Theorem 1, D35); leave it out to get that default, or set "
                        "allow_outside_theorem = true to run anyway",
                    )
        ks_min = 1.0 + g.kp * (kM + 1.0)
        ks = ks_min if g.ks is None else g.ks
        g = dataclasses.replace(g, kM=kM, kC=kC, ks=ks)  # re-validated: the default ks may leave the range
        if not allow:
            if ks < ks_min * (1 - _BOUND_RTOL):
                raise ScenarioError(
                    "gains.ks",
                    ks,
                    f"ks >= 1 + kp(kM + 1) = {ks_min:.6g} (Theorem 1); set allow_outside_theorem = true to run anyway",
                )
            b_max = ks / (ks * g.kp + g.kg)
            if g.b >= b_max:
                raise ScenarioError(
                    "gains.b",
                    g.b,
                    f"0 < b < ks/(ks kp + kg) = {b_max:.6g} (Theorem 1); set allow_outside_theorem = true to run "
                    "anyway",
                )
        return g

    # -- derived quantities --------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return MODEL_DIMS[self.model]

    @property
    def N(self) -> int:
        return len(self.initial_positions)

    @property
    def num_slots(self) -> int:
        """T/Δt: the number of slots of an episode (N̄_m = N·T/Δt)."""
        return int(round(self.T / self.dt))

    def array(self, name: str) -> np.ndarray:
        """``initial_positions``, ``initial_velocities``, ``offsets`` or ``K`` as a float64 array."""
        value = getattr(self, name)
        if value is None and name == "initial_velocities":
            return np.zeros((self.N, self.n))
        return np.array(value, dtype=np.float64)

    @property
    def edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Undirected edge list (i < j) of the graph: neighbours are the non-zero k_ij (D9)."""
        K = self.array("K")
        i, j = np.nonzero(np.triu(K, 1))
        return i.astype(np.int64), j.astype(np.int64), K[i, j]

    @property
    def alpha(self) -> np.ndarray:
        """α_i = Σ_j k_ij, shape [N]."""
        return self.array("K").sum(axis=1)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with top-level fields or dotted sub-fields changed (``"trigger.eta": 3``), re-validated."""
        data = self.to_dict()
        for key, value in changes.items():
            target = data
            parts = key.split(".")
            for part in parts[:-1]:
                if target.get(part) is None:
                    target[part] = {}
                target = target[part]
            target[parts[-1]] = value
        return Scenario.from_dict(data)

    # -- (de)serialisation ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain dict with the file's field names (None fields, and ``gains.projection`` when false, left
        out: the sidecars of the shipped policies and schedules were written before that field existed and
        are compared against this dict)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None or (isinstance(value, Channel) and value == Channel()):
                continue  # the perfect channel left out: the shipped sidecars predate channels
            if isinstance(value, Perturbation | Channel):
                value = value.to_dict()  # defaults left out, as gains.projection below
            elif dataclasses.is_dataclass(value):
                value = {k: v for k, v in dataclasses.asdict(value).items() if v is not None}
                if value.get("projection") is False:
                    del value["projection"]
            elif f.name == "theta_scale":
                value = list(value)
            elif isinstance(value, tuple):
                value = [list(row) for row in value]
            out[f.name] = value
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def to_toml(self) -> str:
        return _dump_toml(self.to_dict())

    def save(self, path: str | Path) -> None:
        path = Path(path)
        if path.suffix == ".toml":
            path.write_text(self.to_toml())
        elif path.suffix == ".json":
            path.write_text(self.to_json())
        else:
            raise ScenarioError("path", str(path), "a file name ending in .json or .toml")

    @classmethod
    def from_dict(cls, data: dict) -> Scenario:
        """Parse the file's structure (a table of fields, sub-tables for gains, trigger, perturbation and
        reference; unknown keys are errors) and construct, which validates."""
        return _from_dict(data)


# ---------------------------------------------------------------------------------------------------
# Parsing the file structure
# ---------------------------------------------------------------------------------------------------
_REQUIRED = ("model", "estimator", "T", "initial_positions", "offsets", "K", "gains", "trigger")
_SUB = {"gains": Gains, "trigger": Trigger, "perturbation": Perturbation, "channel": Channel, "reference": Reference}
_SUB_REQUIRED = {"gains": ("kp", "kg"), "trigger": ("eta",)}


def _check_keys(prefix: str, data: dict, allowed: list[str]) -> None:
    for key in data:
        if key in allowed:
            continue
        name = f"{prefix}{key}" if isinstance(key, str) else f"{prefix}{_short(key)}"
        hint = ""
        if isinstance(key, str):
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"did you mean '{close[0]}'? " if close else ""
        raise ScenarioError(name, data[key], f"no such field; {hint}known fields: {sorted(allowed)}")


def _table(name: str, cls: type, data: Any) -> Any:
    """A sub-table (dict) → its dataclass; an instance of the dataclass passes through."""
    if isinstance(data, cls):
        return data
    if not isinstance(data, dict):
        raise ScenarioError(name, data, "a table/object")
    _check_keys(f"{name}.", data, [f.name for f in dataclasses.fields(cls)])
    for key in _SUB_REQUIRED.get(name, ()):
        if key not in data:
            raise ScenarioError(f"{name}.{key}", None, "a value (this field is required)")
    return cls(**data)


def _from_dict(data: Any) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError("<root>", data, "a table/object of scenario fields")
    _check_keys("", data, [f.name for f in dataclasses.fields(Scenario)])
    for key in _REQUIRED:
        if key not in data:
            raise ScenarioError(key, None, "a value (this field is required)")
    kwargs = dict(data)
    # the model is checked first: the sub-tables' messages (e.g. the body frame) may depend on it
    _choice("model", kwargs["model"], tuple(MODEL_DIMS), f"one of {sorted(MODEL_DIMS)}")
    for key, cls in _SUB.items():
        if key in kwargs and not (key == "reference" and kwargs[key] is None):
            kwargs[key] = _table(key, cls, kwargs[key])
    return Scenario(**kwargs)


def _dump_toml(data: dict) -> str:
    """A TOML writer for the scenario's shape: scalars, strings, matrices and one level of tables."""

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, int | float):
            return repr(float(v)) if isinstance(v, float) else str(v)
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        raise TypeError(f"cannot write {type(v).__name__} to TOML")

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {value(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"
