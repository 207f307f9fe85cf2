"""The lean VecEnv of issue 16 (D62): infos built when first read (:class:`etc_marl.envs.infos.StepInfos`), and the
observation fill's symlog, which skips log1p for exact zeros, against an independent per-entry computation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from etc_marl import BatchSimulator, preset
from etc_marl.core.layout import LHS1, LHS2, RHS1, RHS2
from etc_marl.core.observation import OBS_DIM, SLICES, Observer, local_observations
from etc_marl.envs.infos import StepInfos


# ---------------------------------------------------------------------------------------------------
# StepInfos
# ---------------------------------------------------------------------------------------------------
def test_step_infos_are_the_eager_list_once_read():
    ended = {1: {"terminal_observation": np.ones(3), "TimeLimit.truncated": True}}
    infos = StepInfos(size=4, ended=ended)
    assert len(infos) == 4 and not infos.built  # the length alone builds nothing
    assert infos == [{}, ended[1], {}, {}] and infos.built
    assert infos[1] is ended[1]
    # every other entry is its own writeable dict, as in the list SB3's VecEnvs return
    infos[0]["x"] = 1
    assert infos[2] == {} and infos[3] == {} and len({id(d) for d in infos}) == 4


@pytest.mark.parametrize(
    "read",
    [
        lambda s: list(s),
        lambda s: list(s[:]),  # VecMonitor
        lambda s: [d for _, d in enumerate(s)],  # collect_rollouts' _update_info_buffer
        lambda s: [s[k] for k in range(len(s))],  # the done entries of collect_rollouts
        lambda s: list(s.copy()),
        lambda s: list(s + []),
        lambda s: [s[-3], s[-2], s[-1]],
    ],
)
def test_step_infos_read_any_way(read):
    ended = {2: {"diverged": True}}
    got = read(StepInfos(size=3, ended=ended))
    assert got == [{}, {}, {"diverged": True}] and got[2] is ended[2]


def test_step_infos_refuse_entries_outside():
    with pytest.raises(ValueError, match=r"ended: entries \[5\] outside \[0, 3\)"):
        StepInfos(size=3, ended={5: {}})
    with pytest.raises(ValueError, match="size: got -1"):
        StepInfos(size=-1)


def test_the_vec_env_builds_no_infos_until_read():
    sb3 = pytest.importorskip("etc_marl.envs.sb3")
    sc = preset("di-formation").replace(T=0.05)  # 5 slots: 4 decisions per episode
    env = sb3.SharedPolicyVecEnv(sc, num_envs=2)
    env.seed(0)
    env.reset()
    n = env.num_envs
    for step in range(4):
        _, _, dones, infos = env.step(np.zeros(n, np.int64))
        assert len(infos) == n and not infos.built
        if step < 3:
            assert not dones.any() and all(d == {} for d in infos)
    assert dones.all()
    for k, info in enumerate(infos):  # the time limit: SB3's keys, in the order of the eager form
        assert list(info) == [
            "terminal_observation",
            "TimeLimit.truncated",
            "episode_P_T",
            "episode_messages",
            "diverged",
        ]
        assert info["TimeLimit.truncated"] is True and info["terminal_observation"].shape == (OBS_DIM,)
        assert info is not infos[(k + 1) % n]


# ---------------------------------------------------------------------------------------------------
# The fill's symlog: sign(x)·log1p(|x|) per entry, float32, exact zeros kept with their sign
# ---------------------------------------------------------------------------------------------------
def _rows(sim) -> np.ndarray:
    """The raw local view [B, N, OBS_DIM] in float64, written out field by field (docs/ENVIRONMENT.md)."""
    B, N, n = sim.B, sim.N, sim.n
    out = np.zeros((B, N, OBS_DIM))
    qs, qsd = sim.reference() if sim.scenarios[0].reference is not None else (sim.q, np.zeros((B, N, n)))
    parts = {
        "e": sim.q_hat - sim.q,
        "e_dot": sim.qd_hat - sim.qd,
        "g_bar": sim.gbar[..., :n],
        "s_bar": sim.sbar[..., :n],
        "v_err": sim.qd - qsd[:, :1],
        "eps": sim.q - qs,
    }
    for name, value in parts.items():
        out[..., SLICES[name].start : SLICES[name].start + n] = value
    sides = sim.sides
    for name, col in (("lhs1", LHS1), ("rhs1", RHS1), ("lhs2", LHS2), ("rhs2", RHS2)):
        out[..., SLICES[name].start] = sides[..., col]
    out[..., SLICES["margin1"].start] = sides[..., RHS1] - sides[..., LHS1]
    out[..., SLICES["margin2"].start] = sides[..., LHS2] - sides[..., RHS2]
    out[..., SLICES["since"].start] = sim.slots[:, None] - 1 - sim.last_broadcast
    return out


def _symlog32(x: float) -> np.float32:
    return np.float32(math.copysign(math.log1p(abs(x)), x) if x != 0.0 else x)


@pytest.mark.parametrize("name", ["di-formation", "di-tracking", "ss-formation"])
def test_the_symlog_fill_is_log1p_entry_by_entry(name):
    sim = BatchSimulator(preset(name), 2)
    sim.reset(seed=3)
    observe = Observer(sim, "symlog")
    rng = np.random.default_rng(1)
    zeros = 0
    for _ in range(6):
        raw = _rows(sim)
        want = np.array([_symlog32(x) for x in raw.ravel()], dtype=np.float32).reshape(raw.shape)
        m = [SLICES["margin1"].start, SLICES["margin2"].start]  # a negative margin that rounds to 0 stays negative
        want[..., m] = np.where((raw[..., m] < 0) & (want[..., m] == 0), np.float32(-1e-45), want[..., m])
        got = observe()
        assert got.view(np.int32).tolist() == want.view(np.int32).tolist()  # the bits, signs of zeros included
        assert local_observations(sim, "symlog").tobytes() == got.tobytes()
        zeros += int(np.count_nonzero(raw == 0.0))
        sim.step(rng.random((sim.B, sim.N)) < 0.5)
    assert zeros > 0  # the skipped entries were exercised


@pytest.mark.parametrize("normalization", ["symlog", "none"])
def test_the_clip_is_maximum_then_minimum_bit_for_bit(normalization):
    from etc_marl.envs.spaces import OBS_BOUNDS, clip_observations

    bound = np.float32(OBS_BOUNDS[normalization])
    special = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, 1e30, -1e30, 1e-45, 3.0], np.float32)
    for obs in (special, np.random.default_rng(0).standard_normal((4, 3, OBS_DIM)).astype(np.float32) * 1e3):
        want = np.minimum(np.maximum(obs, -bound), bound)  # np.clip's values, NaN payloads and zeros' signs kept
        got = obs.copy()
        assert clip_observations(got, normalization) is got
        assert got.view(np.int32).tolist() == want.view(np.int32).tolist()
