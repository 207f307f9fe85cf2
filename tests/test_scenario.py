"""Scenario validation (every error names its field, the value and what was expected), replace(),
presets and JSON/TOML round trips."""

import copy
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
            allow_outside_theorem=True, mismatch=0.05, substeps=6, name="odd one",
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
