"""The built-in scenario families: the paper's systems on missions they were not tuned on.

Each takes a preset's model, gains, estimator and triggering parameters and draws the mission: the team size
N (4 to 10 agents on a regular polygon of side 2, the paper's hexagon being N = 6), a connected ring-with-chords
graph of degree at most 4 with the paper's spring weights (0.185 on the ring, half on chords), starting
positions uniform in [−6, 6]² (the paper's starts lie in [−1.3, 4.8] × [−4.6, 3.4]), the perturbation level
D_max and the horizon T ∈ {2, 4, 6} s.

* ``di-formation-family``, ``ss-formation-family``: the formation presets' systems on such missions.
* ``di-manoeuvre``: the DI tracking preset's system (k₀ = 2) along a drawn manoeuvre (D31) — a Lissajous
  figure or straight legs joined by turns, starting at agent 1's start — with T ∈ {4, 6} s: the paper's
  constant-speed circle is a steady state, where periodic broadcasting is hard to beat.
* ``di-gusts``, ``ss-gusts``: the formation families with gusty perturbations (``perturbation.process =
  "gusts"``, D30): drawn mean calm and gust durations and calm level.
* ``ss-mixed-team``: ss-formation-family with a mixed team (D35): agent i's true mass and inertia (M_b and its
  C_b) are θ_nominal's times a factor drawn uniform in [0.9, 1.1] per agent, A4's bounds, while every agent's
  controller starts from θ_nominal (mismatch Ξ as the paper's) — one shared policy must serve ships of
  different masses. Theorem 1's k_M and k_C are those of the heaviest possible ship (1.1 × the paper's) and
  k_s its bound 1 + k_p(k_M + 1), the same on every draw, so a family's draws run in one batch (D32).

docs/ENVIRONMENT.md ("Scenario families") lists what each draws.
"""

from __future__ import annotations

import math

from etc_marl.scenario.family import Family
from etc_marl.scenario.presets import preset
from etc_marl.scenario.schema import MODEL_BOUNDS, ScenarioError

__all__ = ["FAMILIES", "family"]


def _mission(base: str, dmax: list[float]) -> dict:
    d = preset(base).to_dict()
    for key in ("initial_positions", "initial_velocities", "offsets", "K", "name"):
        d.pop(key, None)
    return {
        **d,
        "T": {"choice": [2.0, 4.0, 6.0]},
        "formation": {"polygon": {"N": [4, 10], "side": 2.0}},
        "graph": {"kind": "ring+chords", "max_degree": 4, "weight": 0.185, "chords": {"randint": [1, 3]}},
        "initial_positions": {"box": [[-6.0, 6.0], [-6.0, 6.0]]},
        "perturbation": {**d.get("perturbation", {}), "dmax": {"uniform": dmax}},
    }


#: The manoeuvres of di-manoeuvre (D31), in "velocity" mode: q₁*(0) = q₁(0). The Lissajous figures peak at
#: 1.2–8 m/s (the paper's circle: 4 m/s) with accelerations up to 6.4 m/s²; the legs turn 34°–138° to
#: either side, at up to 5 m/s.
_MANOEUVRES = [
    {
        "kind": "lissajous",
        "amplitude_x": {"uniform": [4.0, 10.0]},
        "amplitude_y": {"uniform": [3.0, 8.0]},
        "omega_x": {"uniform": [0.3, 0.8]},
        "omega_y": {"uniform": [0.3, 0.8]},
        "phase": {"uniform": [-math.pi, math.pi]},
    },
    {
        "kind": "legs",
        "speed": {"uniform": [2.0, 5.0]},
        "leg_duration": {"uniform": [0.5, 2.5]},
        "turn_angle": {"choice": [{"uniform": [-2.4, -0.6]}, {"uniform": [0.6, 2.4]}]},
        "turn_duration": {"uniform": [0.5, 1.5]},
        "heading": {"uniform": [-math.pi, math.pi]},
    },
]

#: Gusts (D30) for di-gusts and ss-gusts: mean calm 0.3–2 s, mean gust 0.1–0.8 s, calm at 0–30 % of D_max.
_GUSTS = {
    "process": "gusts",
    "calm": {"loguniform": [0.3, 2.0]},
    "gust": {"loguniform": [0.1, 0.8]},
    "calm_level": {"uniform": [0.0, 0.3]},
}


def _manoeuvre(base: str, dmax: list[float]) -> dict:
    return {**_mission(base, dmax), "T": {"choice": [4.0, 6.0]}, "reference": {"choice": _MANOEUVRES}}


def _gusty(base: str, dmax: list[float]) -> dict:
    d = _mission(base, dmax)
    return {**d, "perturbation": {**d["perturbation"], **_GUSTS}}


#: The per-agent mass/inertia factors of ss-mixed-team (D35): A4's whole box.
_MIXED_TEAM = (0.9, 1.1)


def _mixed_team(base: str, dmax: list[float]) -> dict:
    d = _mission(base, dmax)
    top = _MIXED_TEAM[1]
    kM, kC = MODEL_BOUNDS[d["model"]]
    gains = {**d["gains"], "kM": kM * top, "kC": kC * top}
    gains["ks"] = 1.0 + gains["kp"] * (gains["kM"] + 1.0)  # Theorem 1's bound for the heaviest ship
    return {**d, "gains": gains, "theta_scale": {"each": {"uniform": list(_MIXED_TEAM)}}}


def _family_dicts() -> dict[str, dict]:
    return {
        # The DI formation preset's system (constant estimator, η = 5) on drawn missions, D_max ∈ [2, 10].
        "di-formation-family": _mission("di-formation", [2.0, 10.0]),
        # The ship formation preset's system (accurate estimator, η = 20) on drawn missions, D_max ∈ [5, 40].
        "ss-formation-family": _mission("ss-formation", [5.0, 40.0]),
        # The DI tracking preset's system (constant estimator, η = 5, k0 = 2) along a drawn manoeuvre, D_max ∈
        # [2, 10], T ∈ {4, 6} s.
        "di-manoeuvre": _manoeuvre("di-tracking", [2.0, 10.0]),
        # The formation families under gusts.
        "di-gusts": _gusty("di-formation", [2.0, 10.0]),
        "ss-gusts": _gusty("ss-formation", [5.0, 40.0]),
        # The ship formation family with a mixed team: per-agent mass/inertia factors in [0.9, 1.1] (D35).
        "ss-mixed-team": _mixed_team("ss-formation", [5.0, 40.0]),
    }


FAMILIES: tuple[str, ...] = tuple(_family_dicts())


def family(name: str) -> Family:
    """One of the built-in families (:data:`FAMILIES`)."""
    table = _family_dicts()
    if name not in table:
        raise ScenarioError("scenario", name, f"one of the families {sorted(table)}")
    return Family({**table[name], "name": name})
