"""Scenario families: pure draws, the generators' guarantees, and errors that name the field."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etc_marl import PRESETS, ScenarioError, preset
from etc_marl.scenario.families import FAMILIES, family
from etc_marl.scenario.family import Family, _rng
from etc_marl.scenario.generators import connected, formation_offsets, graph_matrix


def _spec(**changes) -> dict:
    d = family("di-formation-family").to_dict()
    d.update(changes)
    return d


@pytest.mark.parametrize("name", PRESETS)
def test_a_plain_scenario_is_a_family_of_one(name):
    sc = preset(name)
    fam = Family(sc)
    assert not fam.random
    assert fam.draw(0) == sc and fam.draw(12345) == sc
    # the same through the file structure, as a dict
    assert Family(sc.to_dict()).draw(3) == sc


@pytest.mark.parametrize("name", FAMILIES)
def test_draw_is_a_pure_function_of_the_seed(name):
    fam = family(name)
    assert fam.draw(7) == fam.draw(7)
    assert family(name).draw(7) == fam.draw(7)  # a new object of the same family draws the same
    draws = {fam.draw(s) for s in range(8)}
    assert len(draws) == 8  # different seeds, different missions


def test_fields_draw_from_their_own_streams():
    """Fixing one field of a family leaves the draws of the others unchanged."""
    fam = family("di-formation-family")
    fixed_T = Family(_spec(T=2.0))
    for s in range(5):
        a, b = fam.draw(s), fixed_T.draw(s)
        assert b.T == 2.0
        assert a.initial_positions == b.initial_positions and a.K == b.K
        assert a.perturbation == b.perturbation


def test_the_polygon_of_six_is_the_papers_hexagon():
    p = formation_offsets("polygon", 6, 2, np.random.default_rng(0), side=2.0)
    np.testing.assert_allclose(p, preset("di-formation").array("offsets"), atol=1e-12)


def test_ring_with_opposite_chords_is_the_papers_graph():
    K = graph_matrix("ring+chords", 6, np.random.default_rng(0), weight=0.185, chord_weight=0.0926)
    np.testing.assert_allclose(K, preset("di-formation").array("K"), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    kind=st.sampled_from(["ring", "ring+chords", "k-nearest", "complete", "random"]),
    N=st.integers(2, 16),
    seed=st.integers(0, 2**32 - 1),
    chords=st.integers(0, 6),
    max_degree=st.integers(2, 5),
)
def test_generated_graphs_are_connected_symmetric_and_bounded(kind, N, seed, chords, max_degree):
    rng = np.random.default_rng(seed)
    offsets = formation_offsets("polygon", N, 2, rng)
    kwargs = {"ring+chords": {"chords": chords, "max_degree": max_degree}, "k-nearest": {"k": 2}}.get(kind, {})
    try:
        K = graph_matrix(kind, N, rng, offsets=offsets, **kwargs)
    except ScenarioError as err:  # only k-nearest may refuse (a disconnected k-nearest graph)
        assert kind == "k-nearest" and err.field == "graph.k"
        return
    assert connected(K)
    np.testing.assert_array_equal(K, K.T)
    assert np.all(np.diag(K) == 0) and np.all(K >= 0)
    if kind == "ring+chords" and N > 2:
        assert (K > 0).sum(axis=1).max() <= max(2, max_degree)


#: What each built-in family declares it draws (etc_marl/scenario/families.py, docs/ENVIRONMENT.md): horizons,
#: D_max range, reference kinds (None: formation only) and perturbation process.
DECLARED = {
    "di-formation-family": {"T": (2.0, 4.0, 6.0), "dmax": (2.0, 10.0), "reference": None, "process": "iid"},
    "ss-formation-family": {"T": (2.0, 4.0, 6.0), "dmax": (5.0, 40.0), "reference": None, "process": "iid"},
    "di-manoeuvre": {"T": (4.0, 6.0), "dmax": (2.0, 10.0), "reference": ("lissajous", "legs"), "process": "iid"},
    "di-gusts": {"T": (2.0, 4.0, 6.0), "dmax": (2.0, 10.0), "reference": None, "process": "gusts"},
    "ss-gusts": {"T": (2.0, 4.0, 6.0), "dmax": (5.0, 40.0), "reference": None, "process": "gusts"},
    "ss-mixed-team": {"T": (2.0, 4.0, 6.0), "dmax": (5.0, 40.0), "reference": None, "process": "iid"},
}
#: The drawn ranges of di-manoeuvre's manoeuvres (D31) and of the gusts (D30).
MANOEUVRE_RANGES = {
    "amplitude_x": (4.0, 10.0),
    "amplitude_y": (3.0, 8.0),
    "omega_x": (0.3, 0.8),
    "omega_y": (0.3, 0.8),
    "phase": (-np.pi, np.pi),
    "speed": (2.0, 5.0),
    "leg_duration": (0.5, 2.5),
    "turn_duration": (0.5, 1.5),
    "heading": (-np.pi, np.pi),
}
GUST_RANGES = {"calm": (0.3, 2.0), "gust": (0.1, 0.8), "calm_level": (0.0, 0.3)}


def test_every_family_declares_what_it_draws():
    assert set(DECLARED) == set(FAMILIES)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(FAMILIES))
def test_every_draw_is_a_valid_scenario_inside_theorem_1(seed, name):
    """A draw validates like any scenario file — connected K, Theorem 1's gain conditions (k_s ≥ 1 + k_p(k_M + 1),
    0 < b < k_s/(k_s k_p + k_g)) — and lands in the family's declared ranges."""
    sc = family(name).draw(seed)
    declared = DECLARED[name]
    g = sc.gains
    assert g.ks >= 1 + g.kp * (g.kM + 1) - 1e-9
    assert 0 < g.b < g.ks / (g.ks * g.kp + g.kg)
    assert 4 <= sc.N <= 10 and sc.T in declared["T"]
    assert connected(sc.array("K"))
    q0 = sc.array("initial_positions")
    assert np.all(np.abs(q0[:, :2]) <= 6.0)
    lo, hi = declared["dmax"]
    assert lo <= sc.perturbation.dmax <= hi
    assert sc.perturbation.process == declared["process"]
    if declared["process"] == "gusts":
        for key, (lo, hi) in GUST_RANGES.items():
            assert lo <= getattr(sc.perturbation, key) <= hi, key
    if declared["reference"] is None:
        assert sc.reference is None and sc.gains.k0 == 0.0
    else:
        ref = sc.reference
        assert ref.kind in declared["reference"] and ref.mode == "velocity" and sc.gains.k0 > 0
        for key, (lo, hi) in MANOEUVRE_RANGES.items():
            value = getattr(ref, key)
            assert value is None or lo <= value <= hi, key
        if ref.kind == "legs":
            assert 0.6 <= abs(ref.turn_angle) <= 2.4


def test_di_manoeuvre_draws_both_kinds_and_both_turns():
    """The reference is a choice of tables whose fields are themselves drawn (family.py): over 60 seeds both
    kinds and both turn directions come up, and the drawn parameters differ from draw to draw."""
    refs = [family("di-manoeuvre").draw(s).reference for s in range(60)]
    kinds = [r.kind for r in refs]
    assert {"lissajous", "legs"} == set(kinds)
    turns = [r.turn_angle for r in refs if r.kind == "legs"]
    assert min(turns) < 0 < max(turns)
    assert len({r.omega_x for r in refs if r.kind == "lissajous"}) == kinds.count("lissajous")


def test_a_drawn_manoeuvre_is_flown_without_divergence():
    """Draws of di-manoeuvre run to T with the kernel's trigger and end on their reference (‖ε₀(T)‖ < 0.5)."""
    from etc_marl import BatchSimulator

    for s in range(4):
        sim = BatchSimulator(family("di-manoeuvre").draw(s), num_episodes=2)
        sim.reset(seed=s)
        while not sim.done:
            sim.step(sim.trigger())
        assert not sim.diverged.any() and sim.eps0.max() < 0.5


def test_options_of_a_choice_are_drawn_in_turn_from_their_own_streams():
    """A choice of tables holding distributions: the chosen table's fields are drawn (each from its own stream,
    so the choice's draw is not reused as a field's), and a bad distribution inside an option is named."""
    options = [{"kind": "legs", "speed": {"uniform": [2.0, 3.0]}}, {"kind": "lissajous", "phase": 0.5}]
    spec = {**_spec(), "gains": {"kp": 1.0, "kg": 15.0, "k0": 2.0}, "reference": {"choice": options}}
    fam = Family(spec)
    draws = [fam.draw(s).reference for s in range(20)]
    assert {r.kind for r in draws} == {"legs", "lissajous"}
    speeds = [r.speed for r in draws if r.kind == "legs"]
    assert all(2.0 <= v <= 3.0 for v in speeds) and len(set(speeds)) == len(speeds)
    assert all(r.phase == 0.5 for r in draws if r.kind == "lissajous")
    # a plain choice of values draws exactly as before options could be tables: the field's stream's first integer
    for s in range(10):
        assert family("di-formation-family").draw(s).T == [2.0, 4.0, 6.0][int(_rng(s, "T").integers(3))]
    bad = {**spec, "reference": {"choice": [{"kind": "legs", "speed": {"uniform": [3.0, 2.0]}}]}}
    with pytest.raises(ScenarioError) as err:
        Family(bad)
    assert err.value.field == "reference[0].speed"


def test_a_drawn_scenario_round_trips_through_a_file(tmp_path):
    sc = family("ss-formation-family").draw(11)
    sc.save(tmp_path / "bug.toml")
    from etc_marl import load_scenario

    back = load_scenario(tmp_path / "bug.toml")
    assert back.replace(name=sc.name) == sc


def test_family_files_load(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        """
model = "DI"
estimator = "constant"
T = { choice = [2.0, 3.0] }
initial_positions = { around = { spread = 1.0 } }
formation = { grid = { N = [4, 9], spacing = 2.0 } }
graph = { kind = "k-nearest", k = 3, weight = 0.2 }
[gains]
kp = 1.0
kg = 15.0
[trigger]
eta = { loguniform = [0.5, 20.0] }
[perturbation]
dmax = { uniform = [0.0, 6.0] }
"""
    )
    fam = Family.load(path)
    assert fam.random and fam.name == "mine" and fam.team_sizes() == list(range(4, 10))
    sc = fam.draw(2)
    assert sc.name == "mine@2" and 0.5 <= sc.trigger.eta <= 20.0


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"T": {"gaussian": [2, 4]}}, "T"),
        ({"T": {"choice": []}}, "T"),
        ({"perturbation": {"dmax": {"uniform": [5, 2]}}}, "perturbation.dmax"),
        ({"perturbation": {"dmax": {"uniform": [1]}}}, "perturbation.dmax"),
        ({"trigger": {"eta": {"loguniform": [0, 2]}, "eta2": 7.5}}, "trigger.eta"),
        ({"substeps": {"randint": [1.5, 4]}}, "substeps"),
        ({"formation": {"polygon": {"N": [1, 4]}}}, "formation.polygon.N"),
        ({"formation": {"polygon": {"N": [6, 4]}}}, "formation.polygon.N"),
        ({"formation": {"star": {"N": 5}}}, "formation"),
        ({"formation": {"polygon": {"N": 5, "radius": 3}}}, "formation.polygon.radius"),
        ({"graph": {"kind": "tree"}}, "graph.kind"),
        ({"graph": {"kind": "ring", "degree": 3}}, "graph.degree"),
        ({"initial_positions": {"disc": 3}}, "initial_positions"),
        ({"model": {"choice": ["DI", "SS"]}}, "model"),
    ],
)
def test_bad_family_specs_name_the_field(changes, field):
    with pytest.raises(ScenarioError) as err:
        Family(_spec(**changes)).draw(0)
    assert err.value.field == field


def test_a_graph_that_cannot_be_connected_is_an_error():
    """Two pairs of agents far apart: each agent's nearest neighbour is its partner, so k = 1 splits the team."""
    spec = {k: v for k, v in _spec().items() if k not in ("formation", "initial_positions")}
    offsets = [[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [11.0, 0.0]]
    fam = Family({**spec, "offsets": offsets, "initial_positions": offsets, "graph": {"kind": "k-nearest", "k": 1}})
    with pytest.raises(ScenarioError, match="connected") as err:
        fam.draw(0)
    assert err.value.field == "graph.k"


def test_bad_draw_seeds_are_refused():
    for seed in (-1, 1.5, "3", True):
        with pytest.raises(ScenarioError):
            family("di-formation-family").draw(seed)
