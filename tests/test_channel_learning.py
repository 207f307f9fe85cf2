"""The family recipe over a lossy channel with acknowledgements (D37, D40, D43; docs/RESULTS.md, "Lossy and
delayed channels"): the example family files, a few-second training through the recipe's entry point, and
the layout-2 policy it exports running where there are acknowledgements and refused where there are none."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from etc_marl.analysis.family_compare import draw_seeds, run_draws
from etc_marl.baselines import LearnedPolicy, Periodic
from etc_marl.baselines.shipped import HERE as SHIPPED
from etc_marl.core.observation import OBS_DIM, OBS_DIM_ACK, layout
from etc_marl.learning.evolution import _widened
from etc_marl.learning.family_recipe import FamilyTrainConfig, train_family
from etc_marl.scenario.families import FAMILIES as FAMILIES_BUILT_IN
from etc_marl.scenario.families import family
from etc_marl.scenario.family import Family

FAMILIES = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "families"
LOSS30 = FAMILIES / "di-formation-family-loss30.toml"
LOSS30_ACK = FAMILIES / "di-formation-family-loss30-ack.toml"


FILES = sorted(FAMILIES.glob("*.toml"))


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_channel_family_files_are_a_built_in_family_over_the_channel(path):
    # each file copies a built-in family field by field; each field has its own stream, so a seed draws the same
    # mission as the built-in family's: the learned and analytic rows meet the missions of the perfect column
    fam = Family.load(path)
    name = next(n for n in FAMILIES_BUILT_IN if path.stem.startswith(n + "-"))
    base = family(name)
    for seed in (0, 1, 5_000_000, 5_000_049):
        got, want = fam.draw(seed).to_dict(), base.draw(seed).to_dict()
        channel = got.pop("channel")
        assert want.pop("channel", {}) == {}  # the built-in families' channel is perfect
        got.pop("name"), want.pop("name")
        assert got == want
        assert channel.get("ack", False) == path.stem.endswith("-ack")
        if "-loss30" in path.stem:
            assert channel["kind"] == "bernoulli" and channel["p_loss"] == 0.3
        else:
            assert channel["kind"] == "gilbert_elliott" and fam.draw(seed).channel.loss_rate() == pytest.approx(0.2)


@pytest.fixture(scope="module")
def ack_policy(tmp_path_factory) -> LearnedPolicy:
    """A policy trained for seconds by the recipe on the ack-on family, its missions shortened to T = 2 s and
    N = 4 (the channel as in the file): DAgger (2 iterations of one draw, a 5-slot lookahead) then one
    generation of the evolution strategy (whose periodic fronts of the validation draws cost the most)."""
    pytest.importorskip("torch", reason="the DAgger stage fits the student with torch (the rl extra)")
    spec = Family.load(LOSS30_ACK).spec
    spec.update(T=2.0, formation={"polygon": {**spec["formation"]["polygon"], "N": 4}})
    out = tmp_path_factory.mktemp("loss30-ack")
    cfg = FamilyTrainConfig(
        out=str(out),
        dagger_iterations=2,
        dagger_draws=1,
        horizon=5,
        generations=1,
        population=1,
        draws=1,
        pool=2,
    )
    return train_family(spec, cfg, log=None)


def test_recipe_trains_a_layout_2_policy_over_a_channel_with_ack(ack_policy):
    # before the recipe read the observation's width, DAgger reshaped the 26-entry view into rows of 25 and failed
    assert ack_policy.meta["obs_layout"] == layout(ack=True)
    assert ack_policy.ack and ack_policy.obs_dim == OBS_DIM_ACK
    assert ack_policy.layers[0][0].shape[1] == OBS_DIM_ACK
    assert ack_policy.meta["family"]["channel"] == {"kind": "bernoulli", "p_loss": 0.3, "ack": True}
    dagger = LearnedPolicy(Path(ack_policy.path).parent / "dagger" / "policy.npz")
    assert dagger.meta["obs_layout"] == layout(ack=True)


def test_ack_policy_runs_on_draws_with_ack_and_is_refused_without(ack_policy):
    seeds = draw_seeds(2)
    fam = Family.load(LOSS30_ACK)
    recs = run_draws(LearnedPolicy(ack_policy.path), fam.draws(seeds), seeds)
    assert [r.seed for r in recs] == seeds
    assert all(np.isfinite(r.P_T) and r.messages >= fam.draw(r.seed).N for r in recs)
    with pytest.raises(ValueError, match="obs_layout.*channel.ack = false"):
        run_draws(LearnedPolicy(ack_policy.path), Family.load(LOSS30).draws(seeds), seeds)


def test_layout_1_start_is_widened_with_zero_weights_on_acked():
    # the evolution stage may start a layout-2 run from a layout-1 student: the ack field gets zero weights,
    # so the search starts from the same decisions
    pol = LearnedPolicy(SHIPPED / "di-formation-family-local.npz")
    layers = _widened(pol, OBS_DIM_ACK)
    assert layers[0][0].shape[1] == OBS_DIM_ACK
    np.testing.assert_array_equal(layers[0][0][:, OBS_DIM:], 0.0)
    np.testing.assert_array_equal(layers[0][0][:, :OBS_DIM], pol.layers[0][0])
    assert _widened(pol, OBS_DIM) is pol.layers


def test_layout_2_start_is_refused_without_ack(ack_policy):
    with pytest.raises(ValueError, match="init: .*26 observation entries.*has 25"):
        _widened(ack_policy, OBS_DIM)


def _channels_example():
    path = Path(__file__).resolve().parents[1] / "examples" / "channels.py"
    spec = importlib.util.spec_from_file_location("channels_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_resend_counts_follow_the_schedule_and_the_losses():
    # examples/channels.py's resend measure (D48): periodic 10 sends again 10 slots later whatever was lost, so
    # every message is followed within 20 slots and none within 5; the categories split by the channel's losses
    ch = _channels_example()
    seeds = draw_seeds(2)
    scenarios = [sc.replace(T=2.0) for sc in Family.load(LOSS30_ACK).draws(seeds)]
    counts = ch.resends(Periodic(10), scenarios, seeds, windows=(5, 20))
    assert set(counts) == {"delivered", "some lost", "all lost"}
    total = sum(n for n, _, _ in counts.values())
    # messages after t = 0 at slots 10, 20, …, at least 20 slots before the end (T = 2 s: 200 slots)
    assert total == sum(sc.N * len(range(10, 200 - 20, 10)) for sc in scenarios)
    assert counts["delivered"][0] > 0 and counts["some lost"][0] > 0  # 30 % loss on 2–4 links
    for n, within5, within20 in counts.values():
        assert within5 == 0 and within20 == n


def test_shipped_channel_policies_are_found_for_their_family_file():
    # `etc-marl compare --scenario FILE` offers a shipped family policy when its sidecar's family draws the same
    # missions, the channel included: each file gets its own policy, of its own layout, and di-formation-family
    # (perfect channel) none of them
    from etc_marl.baselines.shipped import select_shipped_family

    shipped = [f for f in FILES if (SHIPPED / f"{f.stem}-local.npz").exists()]
    assert {f.stem for f in shipped} >= {LOSS30.stem, LOSS30_ACK.stem, "di-formation-family-bursty-ack"}
    for f in FILES:
        fam = Family.load(f)
        picked = select_shipped_family(fam.to_dict())
        assert [p.stem for p in picked] == ([f"{f.stem}-local"] if f in shipped else []), f.name
        if picked:
            assert LearnedPolicy(picked[0]).ack == fam.draw(0).channel.ack
    for name in ("di-formation-family", "ss-formation-family"):
        perfect = {p.stem for p in select_shipped_family(family(name).to_dict())}
        assert not perfect & {f"{f.stem}-local" for f in FILES}


def test_teacher_copies_meet_the_episodes_own_losses():
    # D47: the teacher's copies of an episode (copy_episodes) lose what the episode loses, so the privileged
    # teacher knows whether a message it tries arrives; stepping both with the same decisions agrees bit for bit
    from etc_marl.core.simulator import BatchSimulator

    sc = Family.load(LOSS30_ACK).draw(5)
    rng = np.random.default_rng(0)
    a = BatchSimulator([sc, sc], parallel=False)
    a.reset([11, 12])
    for _ in range(30):
        a.step(rng.random((2, sc.N)) < 0.3)
    b = BatchSimulator([sc, sc], parallel=False)
    b.reset(0)
    b.copy_episodes(np.arange(2), a, np.arange(2))
    lost = 0
    for _ in range(40):
        bc = rng.random((2, sc.N)) < 0.5
        a.step(bc)
        b.step(bc)
        np.testing.assert_array_equal(a.lost, b.lost)
        np.testing.assert_array_equal(a.acked, b.acked)
        np.testing.assert_array_equal(a.X, b.X)
        lost += int(a.lost.sum())
    assert lost > 0  # the channel did lose messages in the compared slots
