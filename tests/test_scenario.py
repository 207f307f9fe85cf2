"""Scenario validation (every error names its field, the value and what was expected), replace(),
presets and JSON/TOML round trips."""

import copy
import dataclasses
import json
import math
import re
import tomllib

import numpy as np
import pytest

from etc_marl import PRESETS, Scenario, ScenarioError, load_scenario, preset, resolve_scenario

PRESET_NAMES = ("di-formation", "ss-formation", "di-tracking", "ss-tracking")


def _numbers(text):
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", text)]


def _raises(data, field):
    """from_dict(data) raises a ScenarioError for ``field`` whose message names the field."""
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(data)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.field == field
    msg = str(err)
    assert field in msg
    return err, msg


@pytest.fixture
def di():
    return preset("di-formation").to_dict()


@pytest.fixture
def ss():
    return preset("ss-formation").to_dict()


def test_presets_listed_and_valid():
    assert set(PRESETS) == set(PRESET_NAMES)
    for name in PRESET_NAMES:
        sc = preset(name)
        assert isinstance(sc, Scenario)
        assert sc.model in ("DI", "SS")
        assert name.startswith(sc.model.lower())
        assert (sc.reference is not None) == name.endswith("tracking")
        # Theorem 1's design choices of the paper
        g = sc.gains
        assert g.ks == pytest.approx(1.0 + g.kp * (g.kM + 1.0), rel=1e-12)
        assert g.b == pytest.approx(1.0 / g.kg, rel=1e-12)
        assert 0.0 < g.b < g.ks / (g.ks * g.kp + g.kg)
        assert (g.k0 > 0.0) == (sc.reference is not None)
        assert sc.num_slots == round(sc.T / sc.dt)
        assert resolve_scenario(name) == sc


def test_unknown_preset():
    with pytest.raises(ScenarioError) as info:
        preset("no-such-preset")
    assert "no-such-preset" in str(info.value)


def test_unknown_top_level_key(di):
    di["colour"] = "blue"
    err, msg = _raises(di, "colour")
    assert "blue" in msg
    assert "model" in msg  # what was expected: the known fields


def test_unknown_gain(di):
    di["gains"]["kd"] = 2.5
    err, msg = _raises(di, "gains.kd")
    assert "2.5" in msg
    assert "kp" in msg


def test_unknown_trigger_key(di):
    di["trigger"]["eta3"] = 1.0
    _raises(di, "trigger.eta3")


@pytest.mark.parametrize("field", ["initial_positions", "offsets", "initial_velocities"])
def test_wrong_shape_of_agent_matrices(di, field):
    di[field] = (np.array(di[field])[:, :1]).tolist()  # N x 1 instead of N x 2
    err, msg = _raises(di, field)
    assert "2" in msg  # the expected number of columns
    assert "shape" in msg


def test_offsets_wrong_number_of_agents(di):
    di["offsets"] = di["offsets"][:5]
    err, msg = _raises(di, "offsets")
    assert "6" in msg and "5" in msg


def test_ss_positions_need_three_columns(ss):
    ss["initial_positions"] = [row[:2] for row in ss["initial_positions"]]
    err, msg = _raises(ss, "initial_positions")
    assert "3" in msg


def test_K_wrong_shape(di):
    di["K"] = (np.array(di["K"])[:5, :5]).tolist()
    err, msg = _raises(di, "K")
    assert "6" in msg and "5" in msg


def test_K_not_symmetric(di):
    K = np.array(di["K"])
    K[0, 1] = 0.3
    di["K"] = K.tolist()
    err, msg = _raises(di, "K")
    assert "symmetric" in msg
    assert "0.3" in msg


def test_K_disconnected(di):
    K = np.zeros((6, 6))
    for i, j in ((0, 1), (1, 2), (3, 4), (4, 5)):
        K[i, j] = K[j, i] = 0.2
    di["K"] = K.tolist()
    err, msg = _raises(di, "K")
    assert "connected" in msg


@pytest.mark.parametrize("data_name", ["di", "ss"])
def test_ks_below_theorem_bound(request, data_name):
    data = request.getfixturevalue(data_name)
    g = data["gains"]
    ks_min = 1.0 + g["kp"] * (g["kM"] + 1.0)
    data["gains"]["ks"] = 0.9 * ks_min
    err, msg = _raises(data, "gains.ks")
    nums = _numbers(msg)
    assert any(math.isclose(x, 0.9 * ks_min, rel_tol=1e-4) for x in nums)  # the value
    assert any(math.isclose(x, ks_min, rel_tol=1e-4) for x in nums)  # the expected bound
    data["allow_outside_theorem"] = True
    sc = Scenario.from_dict(data)
    assert sc.gains.ks == pytest.approx(0.9 * ks_min)
    assert sc.allow_outside_theorem is True


@pytest.mark.parametrize("data_name", ["di", "ss"])
def test_b_above_theorem_bound(request, data_name):
    data = request.getfixturevalue(data_name)
    g = data["gains"]
    b_max = g["ks"] / (g["ks"] * g["kp"] + g["kg"])
    for b in (b_max, 1.5 * b_max):
        data["gains"]["b"] = b
        data["allow_outside_theorem"] = False
        err, msg = _raises(data, "gains.b")
        assert any(math.isclose(x, b_max, rel_tol=1e-4) for x in _numbers(msg))
        data["allow_outside_theorem"] = True
        assert Scenario.from_dict(data).gains.b == pytest.approx(b)
    # just inside the bound is accepted without the flag
    data["allow_outside_theorem"] = False
    data["gains"]["b"] = 0.99 * b_max
    assert Scenario.from_dict(data).gains.b == pytest.approx(0.99 * b_max)


def test_other_invalid_fields(di, ss):
    cases = [
        ("model", "XX"),
        ("estimator", "magic"),
        ("trigger.eta", -1.0),
        ("trigger.eta2", 0.0),
        ("gains.kp", -1.0),
        ("perturbation.dmax", -2.0),
        ("T", 0.0),
    ]
    for field, value in cases:
        data = copy.deepcopy(di)
        target = data
        *parents, leaf = field.split(".")
        for part in parents:
            target = target[part]
        target[leaf] = value
        err, msg = _raises(data, field)
        assert repr(value) in msg or str(value) in msg
    # the DI model has no body frame
    data = copy.deepcopy(di)
    data["perturbation"]["frame"] = "body"
    _raises(data, "perturbation.frame")
    data = copy.deepcopy(ss)
    data["perturbation"]["frame"] = "sideways"
    _raises(data, "perturbation.frame")
    # ...but the ship has one
    data["perturbation"]["frame"] = "body"
    assert Scenario.from_dict(data).perturbation.frame == "body"
    # k0 > 0 needs a reference to track
    data = copy.deepcopy(di)
    data["gains"]["k0"] = 1.0
    _raises(data, "gains.k0")
    # missing required field
    data = copy.deepcopy(di)
    del data["K"]
    _raises(data, "K")


def test_replace_dotted_and_revalidates():
    sc = preset("di-formation")
    sc2 = sc.replace(T=1.0, estimator="accurate", **{"trigger.eta": 3.0, "perturbation.dmax": 0.0})
    assert sc2.T == 1.0 and sc2.num_slots == round(1.0 / sc.dt)
    assert sc2.estimator == "accurate"
    assert sc2.trigger.eta == 3.0
    assert sc2.trigger.eta2 == sc.trigger.eta2
    assert sc2.perturbation.dmax == 0.0
    assert sc2.K == sc.K and sc2.gains == sc.gains
    # the original is untouched
    assert sc.T == 2.0 and sc.trigger.eta == 5.0 and sc.perturbation.dmax == 6.0
    with pytest.raises(ScenarioError) as info:
        sc.replace(**{"trigger.eta": -3.0})
    assert info.value.field == "trigger.eta"
    with pytest.raises(ScenarioError) as info:
        sc.replace(**{"gains.ks": 1.0})
    assert info.value.field == "gains.ks"
    with pytest.raises(ScenarioError) as info:
        sc.replace(**{"gains.nope": 1.0})
    assert info.value.field == "gains.nope"


def _variants():
    out = [preset(n) for n in PRESET_NAMES]
    out.append(
        preset("ss-tracking").replace(
            allow_outside_theorem=True,
            mismatch=0.05,
            substeps=6,
            name="odd one",
            **{"reference.mode": "position", "perturbation.frame": "body", "gains.ks": 100.0, "gains.gamma": 0.3},
        )
    )
    out.append(preset("di-formation").replace(initial_velocities=[[0.5, -1.0]] * 6, dt=0.02, T=1.0))
    return out


@pytest.mark.parametrize("sc", _variants(), ids=lambda s: s.name)
@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_file_round_trip(tmp_path, sc, suffix):
    path = tmp_path / f"scenario{suffix}"
    sc.save(path)
    loaded = load_scenario(path)
    assert loaded == sc
    assert resolve_scenario(str(path)) == sc
    # the text itself is valid JSON / TOML of the same dict
    text = path.read_text()
    parsed = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    assert Scenario.from_dict(parsed) == sc


@pytest.mark.parametrize("sc", _variants(), ids=lambda s: s.name)
def test_dict_round_trip(sc):
    assert Scenario.from_dict(sc.to_dict()) == sc
    assert Scenario.from_dict(json.loads(sc.to_json())) == sc
    assert Scenario.from_dict(tomllib.loads(sc.to_toml())) == sc


def test_save_bad_suffix(tmp_path):
    with pytest.raises(ScenarioError):
        preset("di-formation").save(tmp_path / "scenario.yaml")


def test_load_invalid_file_names_the_field(tmp_path):
    data = preset("di-formation").to_dict()
    data["gains"]["ks"] = 0.5
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "gains.ks"


# ---------------------------------------------------------------------------------------------------
# Every input answered (issue 11): each signature below crashed, hung or simulated non-finite numbers
# before the ranges of the schema's docstring were enforced.
# ---------------------------------------------------------------------------------------------------
_NUMBER_FIELDS = [
    "T",
    "dt",
    "substeps",
    "mismatch",
    "gains.kp",
    "gains.kg",
    "gains.ks",
    "gains.k0",
    "gains.b",
    "gains.gamma",
    "gains.kM",
    "gains.kC",
    "trigger.eta",
    "trigger.eta2",
    "perturbation.dmax",
]
_MATRIX_FIELDS = ["initial_positions", "initial_velocities", "offsets", "K"]


def _with(data, field, value):
    data = copy.deepcopy(data)
    target = data
    *parents, leaf = field.split(".")
    for part in parents:
        target = target[part]
    target[leaf] = value
    return data


def _refused(data, field, *expected):
    """A ScenarioError for ``field`` whose message also holds each of ``expected`` (the range)."""
    err, msg = _raises(data, field)
    for text in expected:
        assert text in msg, (text, msg)
    return err, msg


@pytest.mark.parametrize("field", _NUMBER_FIELDS)
def test_400_digit_integer_in_a_number_field(di, field):
    # was OverflowError (int too large to convert to float), or for substeps an int64 overflow later
    expected = "an integer from 1 to 1000" if field == "substeps" else "a number in"  # the range follows
    _refused(_with(di, field, 10**400), field, expected)
    _refused(_with(di, field, -(10**400)), field, expected)


@pytest.mark.parametrize("field", _MATRIX_FIELDS)
def test_400_digit_integer_in_a_matrix(di, field):
    i, j = (0, 1) if field == "K" else (0, 0)
    m = copy.deepcopy(di[field])
    m[i][j] = 10**400
    if field == "K":
        m[j][i] = 10**400
    _, msg = _refused({**di, field: m}, field, f"{field}[{i}][{j}]")


def test_horizon_beyond_float64_slots(di):
    # T/dt = 1e600 was an OverflowError in round(); now T and dt have ranges
    _refused({**di, "T": 1e300, "dt": 1e-300}, "T", "(0, 100000]")
    _refused({**di, "dt": 1e-300}, "dt", "[1e-06, 10]")
    _refused({**di, "T": 2e5}, "T", "100000")
    # more than 10⁶ slots
    _refused({**di, "T": 2e4, "dt": 0.01}, "T", "1000000 slots")


def test_zero_slots_refused_two_slots_run(di):
    # T = 1e-12 passed the whole-slots test with T/dt = 1e-10 ≈ 0 slots; simulate then hit an IndexError
    _refused({**di, "T": 1e-12}, "T", "from 2 to 1000000 slots")
    # one slot has no broadcast decision after t = 0: the environments cannot step it
    _refused({**di, "T": 0.01}, "T", "from 2 to 1000000 slots")
    from etc_marl.analysis.rollout import rollout

    sc = Scenario.from_dict({**di, "T": 0.02})
    assert sc.num_slots == 2
    assert rollout(sc, "never", seed=0).metrics(0).to_dict()["messages"] == sc.N  # the t = 0 broadcast only


@pytest.mark.parametrize("field", ["model", "estimator", "perturbation.frame", "reference.mode", "reference.kind"])
@pytest.mark.parametrize("value", [[], {}, 3, None])
def test_unhashable_or_non_string_choice(field, value):
    data = preset("di-tracking").to_dict()  # has a reference table
    _refused(_with(data, field, value), field)  # model = [] was TypeError: unhashable type: 'list'


@pytest.mark.parametrize("substeps", [10**30, 10**6, 1001, 0, 2.0, True])
def test_substeps_bounded(di, substeps):
    # 10**30 validated then overflowed the kernel's int64; 10**6 validated and hung on the first slot
    _refused({**di, "substeps": substeps}, "substeps", "an integer from 1 to 1000")


def test_substeps_at_the_bound_runs(di):
    from etc_marl.core.simulator import BatchSimulator

    sim = BatchSimulator(Scenario.from_dict({**di, "substeps": 1000, "T": 0.02}), 1)
    sim.reset(0)
    assert np.all(np.isfinite(sim.P)) and not sim.diverged.any()


def test_huge_dmax_refused_and_largest_runs(di):
    from etc_marl.core.simulator import BatchSimulator

    # 1.7e308 validated, then numpy's uniform(−h, h) raised OverflowError in reset()
    _refused(_with(di, "perturbation.dmax", 1.7e308), "perturbation.dmax", "[0, 1e+06]")
    sim = BatchSimulator(Scenario.from_dict(_with(di, "perturbation.dmax", 1e6)), 1)
    sim.reset(0)
    assert np.all(np.isfinite(sim.sides)) and np.all(np.isfinite(sim.P))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gains.kC", 1e300),
        ("gains.b", 5e-324),
        ("trigger.eta2", 1e300),
        ("gains.kp", 1e300),
        ("trigger.eta", 1e300),
        ("gains.k0", 5e-324),
    ],
)
def test_gains_that_made_a_side_infinite(field, value):
    # each validated, and a side of Theorem 1 became inf for every agent: every agent broadcast every slot
    data = preset("di-tracking").to_dict()
    data["allow_outside_theorem"] = True
    _refused(_with(data, field, value), field, "1e+06")


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_extreme_accepted_scenario_has_finite_sides(name):
    """The ranges' far ends together: Theorem 1's sides and P stay finite (the docstring's claim)."""
    from etc_marl.core.simulator import BatchSimulator

    d = preset(name).to_dict()
    n = len(d["initial_positions"][0])
    big = {"kp": 1e6, "kg": 1e6, "ks": 1e6, "b": 1e-6, "kC": 1e6, "kM": 1e6, "gamma": 1e6}
    if "reference" in d:
        big["k0"] = 1e6
    d.update(
        allow_outside_theorem=True,
        substeps=1000,
        T=0.05,
        initial_positions=[[1e4 * (-1) ** i] * n for i in range(6)],
        initial_velocities=[[1e4] * n] * 6,
        offsets=[[-1e4 * (-1) ** i] * n for i in range(6)],
        K=[[0.0 if i == j else 1e6 for j in range(6)] for i in range(6)],
    )
    d["gains"].update(big)
    d["trigger"].update(eta=1e6, eta2=1e6)
    d["perturbation"]["dmax"] = 1e6
    sim = BatchSimulator(Scenario.from_dict(d), 1)
    sim.reset(0)
    for _ in range(3):
        # a diverged episode is put back to its start-of-slot state, which is in range: finite either way
        assert np.all(np.isfinite(sim.sides)) and np.all(np.isfinite(sim.P))
        sim.step(sim.trigger())


@pytest.mark.parametrize("field", _MATRIX_FIELDS)
@pytest.mark.parametrize("bad", [True, "1.5", None, [1.0]])
def test_matrix_entries_must_be_numbers(di, field, bad):
    # np.array(..., dtype=float64) turned True into 1.0 and "1.5" into 1.5 silently
    i, j = (0, 1) if field == "K" else (1, 0)
    m = copy.deepcopy(di[field])
    m[i][j] = bad
    if field == "K":
        m[j][i] = bad
    err, msg = _refused({**di, field: m}, field, f"{field}[{i}][{j}]", "no booleans or strings")


def test_whole_matrix_of_bools_or_strings_refused(di):
    _refused({**di, "K": [[bool(x) for x in row] for row in di["K"]]}, "K")
    _refused({**di, "offsets": [[str(x) for x in row] for row in di["offsets"]]}, "offsets")
    _refused({**di, "offsets": np.array(di["offsets"], dtype=str)}, "offsets")
    _refused({**di, "K": np.array(di["K"]) > 0}, "K")  # a boolean array
    # numeric numpy arrays are fine
    assert Scenario.from_dict({**di, "K": np.array(di["K"])}) == preset("di-formation")


@pytest.mark.parametrize("field", ["initial_positions", "initial_velocities", "offsets"])
def test_state_magnitudes_bounded(di, field):
    # starting positions of 1e300 validated and gave NaN rewards
    _refused({**di, field: [[1e300 * (x or 1.0) for x in row] for row in di[field]]}, field, "[-10000, 10000]")
    _refused({**di, field: [[math.nan] * 2] * 6}, field)
    edge = [[1e4, -1e4]] + [[float(i), 0.0] for i in range(1, 6)]
    assert Scenario.from_dict({**di, field: edge}).array(field)[0, 0] == 1e4
    _refused({**di, field: [[1e4 + 1e-8, 0.0]] + edge[1:]}, field)


def test_K_entries_range(di):
    K = copy.deepcopy(di["K"])
    K[0][1] = K[1][0] = -0.2
    _refused({**di, "K": K}, "K", "0 or a number in [1e-06, 1e+06]")
    K[0][1] = K[1][0] = 1e300
    _refused({**di, "K": K}, "K")


def test_team_size_bounded(di):
    _refused({**di, "initial_positions": [[0.0, 0.0]]}, "initial_positions", "from 2 to 1024 agents")
    _refused({**di, "initial_positions": [[0.0, 0.0]] * 1025}, "initial_positions", "from 2 to 1024")


def test_huge_integer_repr_and_deep_nesting_in_a_value(di):
    # the error message itself must not fail: repr() of a 10⁴-digit int is a ValueError, of a 10⁵-deep list a
    # RecursionError
    _refused({**di, "T": 10**10000}, "T")
    deep = []
    for _ in range(100_000):
        deep = [deep]
    _refused({**di, "T": deep}, "T")
    _refused({**di, "K": deep}, "K")
    _refused(_with(di, "gains.projection", deep), "gains.projection")


@pytest.mark.parametrize("text", ["[]", "42", "null", '"x"', "true"])
def test_json_file_that_is_not_an_object(tmp_path, text):
    # was AttributeError: 'list' object has no attribute 'setdefault'
    path = tmp_path / "s.json"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "scenario" and "top level" in str(info.value)


@pytest.mark.parametrize(
    ("suffix", "text"),
    [
        (".json", "[" * 100_000 + "]" * 100_000),
        (".json", '{"T": ' * 100_000 + "1" + "}" * 100_000),
        (".toml", "a = " + "[" * 100_000 + "]" * 100_000),
    ],
)
def test_absurdly_nested_file(tmp_path, suffix, text):
    # was RecursionError
    path = tmp_path / f"s{suffix}"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        resolve_scenario(str(path))
    assert info.value.field == "scenario" and "depth" in str(info.value)


@pytest.mark.parametrize("suffix", [".json", ".toml"])
@pytest.mark.parametrize("encoding", ["latin-1", "utf-16"])
def test_file_not_utf8(tmp_path, suffix, encoding):
    # was UnicodeDecodeError
    sc = preset("di-formation").replace(name="café")
    path = tmp_path / f"s{suffix}"
    text = json.dumps(sc.to_dict(), ensure_ascii=False) if suffix == ".json" else "# café\n" + sc.to_toml()
    assert "é" in text
    path.write_bytes(text.encode(encoding))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "scenario" and "UTF-8" in str(info.value)


def test_directory_path(tmp_path):
    # was IsADirectoryError
    (tmp_path / "dir.json").mkdir()
    for spec in (tmp_path / "dir.json", str(tmp_path / "dir.json")):
        with pytest.raises(ScenarioError) as info:
            resolve_scenario(spec)
        assert info.value.field == "scenario" and "directory" in str(info.value)
    with pytest.raises(ScenarioError):
        resolve_scenario(str(tmp_path))  # a directory without a suffix


def test_file_with_too_many_digits(tmp_path):
    # json.loads raises a plain ValueError (not a JSONDecodeError) for an integer of more than 4300 digits
    path = tmp_path / "s.json"
    path.write_text(json.dumps({**preset("di-formation").to_dict()})[:-1] + ', "T": ' + "9" * 5000 + "}")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.field == "scenario"


@pytest.mark.parametrize("spec", [42, None, b"di-formation", ["di-formation"], "x" * 5000 + ".json", "a\x00b.json"])
def test_odd_specs(spec):
    with pytest.raises(ScenarioError) as info:
        resolve_scenario(spec)
    assert info.value.field == "scenario"


# ---------------------------------------------------------------------------------------------------
# The dataclasses validate themselves; from_dict only parses
# ---------------------------------------------------------------------------------------------------
def _kwargs(sc):
    return {
        f: getattr(sc, f)
        for f in (
            "model",
            "estimator",
            "T",
            "initial_positions",
            "offsets",
            "K",
            "gains",
            "trigger",
            "perturbation",
            "name",
        )
    }


def test_direct_construction_is_validated():
    from etc_marl.scenario import Gains, Perturbation, Reference, Trigger

    base = _kwargs(preset("di-formation"))
    # was built, and failed later with a KeyError in the simulator
    with pytest.raises(ScenarioError) as info:
        Scenario(**{**base, "model": "XX"})
    assert info.value.field == "model"
    with pytest.raises(ScenarioError) as info:
        Scenario(**{**base, "T": -1})
    assert info.value.field == "T"
    with pytest.raises(ScenarioError) as info:
        Scenario(**{**base, "gains": {"kp": 1.0, "kg": 15.0}})
    assert info.value.field == "gains"
    for build, field in (
        (lambda: Gains(kp=-1, kg=15), "gains.kp"),
        (lambda: Gains(kp=1, kg=15, b=0), "gains.b"),
        (lambda: Trigger(eta=math.nan), "trigger.eta"),
        (lambda: Trigger(eta=1, eta2=0), "trigger.eta2"),
        (lambda: Perturbation(dmax=-1), "perturbation.dmax"),
        (lambda: Perturbation(frame="up"), "perturbation.frame"),
        (lambda: Reference(mode="speed"), "reference.mode"),
        (lambda: Gains(kp=1, kg=15, projection=1), "gains.projection"),
    ):
        with pytest.raises(ScenarioError) as info:
            build()
        assert info.value.field == field


def test_direct_construction_resolves_model_defaults():
    from etc_marl.scenario import Gains, Trigger

    for name in ("di-formation", "ss-formation"):
        sc = preset(name)
        g = sc.gains
        # Gains(kp, kg) left ks = None and a TypeError followed in the simulator
        built = Scenario(
            **{
                **_kwargs(sc),
                "gains": Gains(kp=g.kp, kg=g.kg),
                "trigger": Trigger(eta=sc.trigger.eta),
                "initial_positions": [list(r) for r in sc.initial_positions],
                "K": sc.array("K"),
            }
        )
        assert built == sc and hash(built) == hash(sc)
        assert built.gains.ks == pytest.approx(1.0 + g.kp * (g.kM + 1.0), rel=1e-15)
        assert built.mismatch == (0.1 if sc.model == "SS" else 0.0)
        assert built.initial_velocities == ((0.0,) * sc.n,) * sc.N
        assert isinstance(built.K, tuple) and all(isinstance(r, tuple) for r in built.K)
        assert all(type(x) is float for r in built.K for x in r)
    # the default ks obeys the range too
    with pytest.raises(ScenarioError) as info:
        Scenario(**{**_kwargs(preset("di-formation")), "gains": Gains(kp=1e6, kg=15.0)})
    assert info.value.field == "gains.ks"


def test_dataclasses_replace_revalidates():
    sc = preset("di-formation")
    assert dataclasses.replace(sc, T=1.0).num_slots == 100
    with pytest.raises(ScenarioError) as info:
        dataclasses.replace(sc, substeps=10**6)
    assert info.value.field == "substeps"


@pytest.mark.parametrize(
    ("where", "typo", "suggestion"),
    [
        ("", "estimater", "estimator"),
        ("", "intial_positions", "initial_positions"),
        ("gains", "kpp", "kp"),
        ("trigger", "eta_2", "eta2"),
        ("perturbation", "dmx", "dmax"),
        ("reference", "mod", "mode"),
    ],
)
def test_unknown_key_did_you_mean(where, typo, suggestion):
    data = preset("di-tracking").to_dict()
    (data[where] if where else data)[typo] = 1
    field = f"{where}.{typo}" if where else typo
    _refused(data, field, f"did you mean '{suggestion}'?")


def test_unknown_non_string_key(di):
    di[3] = 1
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(di)
    assert "known fields" in str(info.value)


def test_projection_left_out_of_to_dict_when_false():
    sc = preset("ss-formation")
    assert "projection" not in sc.to_dict()["gains"]
    on = sc.replace(**{"gains.projection": True})
    assert on.to_dict()["gains"]["projection"] is True
    assert Scenario.from_dict(on.to_dict()) == on and on != sc


def test_shipped_sidecars_match_the_presets():
    """The shipped policies' and schedules' sidecars embed scenario dicts that training compares with
    ``to_dict()`` (a warm start refuses a schedule searched on another scenario): they must stay equal."""
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    files = sorted((root / "etc_marl" / "baselines" / "shipped").glob("*.json"))
    files += sorted((root / "examples" / "schedules").glob("*.json"))
    checked = 0
    for path in files:
        meta = json.loads(path.read_text())
        if "family" in meta:  # a family policy: test_shipped_family_policies_are_found_for_their_family
            continue
        embedded = meta.get("scenario") or meta.get("config", {}).get("scenario")
        if not embedded:
            continue
        assert embedded == preset(embedded["name"]).replace(T=embedded["T"]).to_dict(), path.name
        checked += 1
    assert checked >= 10


def test_shipped_family_policies_are_found_for_their_family():
    """Each shipped family policy is picked for the built-in family it was trained on, and for no other."""
    from etc_marl.baselines.shipped import HERE, select_shipped_family
    from etc_marl.scenario.families import FAMILIES, family

    shipped = {p.stem: json.loads(p.read_text())["scenario"] for p in HERE.glob("*.json")}
    shipped = {k: v for k, v in shipped.items() if isinstance(v, str)}
    assert {"di-formation-family-local", "ss-formation-family-local", "ss-gusts-local"} <= set(shipped)
    for name in FAMILIES:
        picked = {p.stem for p in select_shipped_family(family(name).to_dict())}
        assert picked == {k for k, fam in shipped.items() if fam == name}, name
    changed = family("di-formation-family").to_dict()
    changed["T"] = {"choice": [3.0, 5.0]}  # another family: the shipped policy is not offered for it
    assert select_shipped_family(changed) == []
