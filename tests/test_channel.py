"""Lossy and delayed channels (D37–D40): the per-edge estimates, the channel's draws and its scenario field."""

import numpy as np
import pytest

from etc_marl import BatchSimulator, preset
from etc_marl.scenario import Channel, Scenario, ScenarioError
from etc_marl.scenario.family import Family


def _rand_run(sims, seed, slots):
    """Step every simulator of ``sims`` with the same pseudo-random decisions; yield after each slot."""
    rng = np.random.default_rng(seed)
    for _ in range(slots):
        bc = rng.random((sims[0].B, sims[0].N)) < 0.3
        for s in sims:
            s.step(bc, active=~s.episode_done)
        yield bc


def _senders(sim, b):
    M = int(sim.graphs.nbr_ptr[b, -1])
    return sim.graphs.nbr_idx[b, :M]


@pytest.mark.parametrize("name", ["di-formation", "ss-formation", "di-tracking"])
@pytest.mark.parametrize("estimator", ["constant", "accurate"])
def test_per_edge_over_a_perfect_channel_is_the_shared_path_bit_for_bit(name, estimator):
    sc = preset(name).replace(estimator=estimator, **{"perturbation.dmax": 2.0})
    shared = BatchSimulator(sc, 3)
    edges = BatchSimulator(sc, 3, per_edge=True)
    assert not shared.per_edge and edges.per_edge
    shared.reset(seed=5)
    edges.reset(seed=5)
    rng = np.random.default_rng(0)
    while not shared.done:
        bc = shared.trigger()  # Theorem 1 decides from the sides, which read the per-edge estimates
        np.testing.assert_array_equal(bc, edges.trigger())
        bc |= rng.random(bc.shape) < 0.05  # and some messages whether or not it sends
        shared.step(bc)
        edges.step(bc)
        np.testing.assert_array_equal(edges.X, shared.X)
        np.testing.assert_array_equal(edges.sides, shared.sides)
    cols = shared._cols.estimate
    for b in range(3):
        np.testing.assert_array_equal(
            edges.edge_estimates[b, : _senders(edges, b).size], shared.X[b, _senders(edges, b), cols]
        )
    assert shared.messages.sum() > 4 * 3 * shared.N  # messages were sent after t = 0


def test_a_lossy_episode_leaves_the_perfect_ones_of_its_batch_as_they_were():
    base = preset("di-formation").replace(**{"perturbation.dmax": 3.0})
    lossy = base.replace(channel={"kind": "bernoulli", "p_loss": 0.5})
    mixed = BatchSimulator([base, lossy, base])
    alone = BatchSimulator(base, 3)
    mixed.reset(seed=[1, 2, 3])
    alone.reset(seed=[1, 2, 3])
    for _ in _rand_run([mixed, alone], 0, 60):
        np.testing.assert_array_equal(mixed.X[[0, 2]], alone.X[[0, 2]])
    assert not np.array_equal(mixed.X[1], alone.X[1])  # the lossy one did change


def test_switching_to_per_edge_mid_run_keeps_the_running_episodes():
    base = preset("di-formation").replace(**{"perturbation.dmax": 3.0})
    sim = BatchSimulator(base, 3)
    ref = BatchSimulator(base, 3)
    sim.reset(seed=7)
    ref.reset(seed=7)
    for _ in _rand_run([sim, ref], 1, 20):
        pass
    assert not sim.per_edge
    sim.reset(seed=50, episodes=[1], scenarios=base.replace(channel={"kind": "bernoulli", "p_loss": 0.3}))
    assert sim.per_edge
    for _ in _rand_run([sim, ref], 2, 40):
        np.testing.assert_array_equal(sim.X[[0, 2]], ref.X[[0, 2]])


def test_p_loss_one_never_resets_an_estimate_after_t0():
    # the constant estimator holds what it received: every per-edge estimate stays the sender's state at t = 0
    sc = preset("di-formation").replace(channel={"kind": "bernoulli", "p_loss": 1.0})
    sim = BatchSimulator(sc, 2)
    sim.reset(seed=3)
    start = sim.edge_estimates.copy()
    assert sim.received[:, : _senders(sim, 0).size].all()  # the t = 0 broadcast initialises every estimate
    senders, n = _senders(sim, 0), sim.n
    np.testing.assert_array_equal(start[0, : senders.size, :n], sim._q0[0][senders])  # q_j(0)
    np.testing.assert_array_equal(start[0, : senders.size, n : 2 * n], sim._qd0[0][senders])  # q̇_j(0)
    sent = 0
    while not sim.done:
        bc = np.ones((sim.B, sim.N), dtype=bool)  # everyone sends every slot: nothing arrives
        sim.step(bc)
        sent += 1
        assert not sim.received.any()
        assert sim.lost[:, : _senders(sim, 0).size].all()
        np.testing.assert_array_equal(sim.edge_estimates, start)
        assert (sim.acked == 0.0).all()  # and every sender learns that nobody holds its message
    assert sent == sim.num_slots - 1
    assert sim.messages.min() == sim.num_slots  # every message counted as sent: the sender cannot know


@pytest.mark.parametrize("d", [1, 3, 5])
def test_a_delay_of_d_slots_delivers_slot_k_content_at_k_plus_d(d):
    sc = preset("di-formation").replace(channel={"kind": "perfect", "delay": d})
    sim = BatchSimulator(sc, 2)
    sim.reset(seed=0)
    own = sim._cols.own
    sent_at: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    rng = np.random.default_rng(4)
    arrivals = 0
    for k in range(1, 60):
        bc = rng.random((sim.B, sim.N)) < 0.3
        sent_at[k] = (bc.copy(), sim.X[:, :, own].copy())  # what a message of slot k carries
        sim.step(bc)
        for b in range(sim.B):
            senders = _senders(sim, b)
            expect = sent_at[k - d][0][b, senders] if k - d >= 1 else np.zeros(senders.size, dtype=bool)
            np.testing.assert_array_equal(sim.received[b, : senders.size], expect)
            arrivals += int(expect.sum())
            for e in np.flatnonzero(expect):  # the constant estimator holds the delivered content
                np.testing.assert_array_equal(sim.edge_estimates[b, e], sent_at[k - d][1][b, senders[e]])
    assert arrivals > 50


def test_delays_drawn_per_message_are_delivered_in_order_within_their_range():
    ch = {"kind": "perfect", "delay": 1, "delay_probs": [0.4, 0.3, 0.3]}  # 1, 2 or 3 slots
    sim = BatchSimulator(preset("di-formation").replace(channel=ch), 2)
    sim.reset(seed=9)
    own = sim._cols.own
    history = {}
    last_arrived = {}  # (b, e) → send slot of the content last delivered
    delays = []
    for k in range(1, 150):
        bc = np.random.default_rng(k).random((sim.B, sim.N)) < 0.5
        history[k] = sim.X[:, :, own].copy()
        sim.step(bc)
        for b in range(sim.B):
            senders = _senders(sim, b)
            for e in np.flatnonzero(sim.received[b, : senders.size]):
                got = sim.edge_estimates[b, e]
                ages = [a for a in range(1, 4) if k - a >= 1 and np.array_equal(history[k - a][b, senders[e]], got)]
                assert ages, "a delivery carries a message of 1 to 3 slots ago"
                s = k - min(ages)
                assert s > last_arrived.get((b, e), 0)  # in order: never older than what arrived before
                last_arrived[(b, e)] = s
                delays.append(min(ages))
    assert set(delays) == {1, 2, 3}


def test_gilbert_elliott_long_run_loss_rate_is_its_stationary_value():
    p_gb, p_bg = 0.05, 0.2
    ch = Channel(kind="gilbert_elliott", p_gb=p_gb, p_bg=p_bg, loss_good=0.02, loss_bad=0.9)
    expected = ch.loss_rate()
    assert expected == pytest.approx((p_bg * 0.02 + p_gb * 0.9) / (p_gb + p_bg))
    sc = preset("di-formation").replace(T=100.0, channel=ch.to_dict())
    sim = BatchSimulator(sc, 4)
    sim.reset(seed=21)
    every = np.ones((sim.B, sim.N), dtype=bool)
    lost = links = 0
    runs, run = [], 0  # lengths of the runs of consecutive losses on link 0 of episode 0
    while not sim.done:
        sim.step(every)
        M = _senders(sim, 0).size
        lost += int(sim.lost[:, :M].sum())
        links += sim.B * M
        if sim.lost[0, 0]:
            run += 1
        elif run:
            runs.append(run)
            run = 0
    # 4 episodes × 24 links × 9999 slots, correlated over ~1/(p_gb + p_bg) = 4 slots: σ of the rate ≈ 0.003
    assert lost / links == pytest.approx(expected, abs=0.015)
    assert np.mean(runs) > 2.5  # bursts: independent losses at this rate would give runs of ≈ 1.2


def test_same_seed_same_losses_whatever_the_decisions_and_the_batch():
    sc = preset("di-formation").replace(channel={"kind": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3})
    a = BatchSimulator(sc, 3)
    b = BatchSimulator(sc, 1)
    c = BatchSimulator(sc, 3)
    a.reset(seed=[10, 11, 12])
    b.reset(seed=11)
    c.reset(seed=[10, 99, 12])
    every = np.ones((3, a.N), dtype=bool)
    differ = False
    for _ in range(100):
        a.step(every)
        b.step(every[:1])
        c.step(every)
        np.testing.assert_array_equal(a.lost[1], b.lost[0])  # one episode alone = the same episode in a batch
        np.testing.assert_array_equal(a.X[1], b.X[0])
        differ |= not np.array_equal(a.lost[1], c.lost[1])
    assert differ  # another seed, other losses
    # the losses are the channel's, not the policy's: sending less loses a subset of the same links' messages
    d = BatchSimulator(sc, 3)
    e = BatchSimulator(sc, 3)
    d.reset(seed=[10, 11, 12])
    e.reset(seed=[10, 11, 12])
    rng = np.random.default_rng(0)
    for _ in range(100):
        some = rng.random((3, d.N)) < 0.4
        d.step(every)
        e.step(some)
        assert not (e.lost & ~d.lost).any()


def test_copy_episodes_carries_the_channel():
    sc = preset("di-formation").replace(
        channel={"kind": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3, "delay": 1, "delay_probs": [0.5, 0.5]}
    )
    a = BatchSimulator(sc, 3)
    a.reset(seed=11)
    for _ in _rand_run([a], 0, 30):
        pass
    b = BatchSimulator(preset("di-formation"), 2)  # a perfect batch: switched to per-edge by the copy
    b.reset(seed=1)
    b.copy_episodes([1], a, [2])
    assert b.per_edge
    rng = np.random.default_rng(3)
    for _ in range(40):
        bc = rng.random((3, a.N)) < 0.3
        a.step(bc)
        b.step(bc[[0, 2]])
        np.testing.assert_array_equal(b.X[1], a.X[2])
        np.testing.assert_array_equal(b.lost[1], a.lost[2])
        np.testing.assert_array_equal(b.edge_estimates[1], a.edge_estimates[2])


@pytest.mark.parametrize(
    ("channel", "field"),
    [
        ({"kind": "bernoulli", "p_loss": 1.5}, "channel.p_loss"),
        ({"kind": "bernoulli", "p_loss": -0.1}, "channel.p_loss"),
        ({"kind": "gilbert_elliott", "p_gb": 2.0}, "channel.p_gb"),
        ({"kind": "gilbert_elliott", "loss_bad": -1}, "channel.loss_bad"),
        ({"kind": "perfect", "p_loss": 0.2}, "channel.p_loss"),
        ({"kind": "lossy"}, "channel.kind"),
        ({"delay": -1}, "channel.delay"),
        ({"delay": 1.5}, "channel.delay"),
        ({"delay_probs": [0.5, 0.2]}, "channel.delay_probs"),
        ({"delay_probs": [1.2, -0.2]}, "channel.delay_probs[0]"),
        ({"ack": "yes"}, "channel.ack"),
        ({"p_los": 0.1}, "channel.p_los"),
    ],
)
def test_bad_channel_parameters_name_the_field(channel, field):
    data = preset("di-formation").to_dict()
    data["channel"] = channel
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(data)
    assert err.value.field == field
    assert field in str(err.value)


def test_channel_in_files_and_families():
    sc = preset("di-formation")
    assert "channel" not in sc.to_dict()  # the perfect channel is left out (the shipped sidecars predate it)
    lossy = sc.replace(channel={"kind": "bernoulli", "p_loss": 0.1, "delay": 2, "ack": True})
    again = Scenario.from_dict(lossy.to_dict())
    assert again == lossy and again.channel.ack and not again.channel.ideal
    fam = Family({**sc.to_dict(), "channel": {"kind": "bernoulli", "p_loss": {"uniform": [0.0, 0.3]}}})
    losses = [fam.draw(s).channel.p_loss for s in range(20)]
    assert len(set(losses)) == 20 and all(0.0 <= x <= 0.3 for x in losses)
    assert fam.draw(4) == fam.draw(4)


def test_ack_is_shared_by_a_batch():
    sc = preset("di-formation")
    with pytest.raises(ScenarioError) as err:
        BatchSimulator([sc, sc.replace(channel={"ack": True})])
    assert err.value.field == "scenario[1].channel.ack"


def test_ack_observation_is_layout_2_and_layout_1_is_unchanged():
    from etc_marl.core.observation import OBS_DIM, OBS_DIM_ACK, layout, local_observations
    from etc_marl.envs.core import FormationBatch

    sc = preset("di-formation")
    assert layout()["version"] == 1 and "acked" not in layout()["fields"]
    two = layout(ack=True)
    assert two["version"] == 2 and two["dim"] == OBS_DIM_ACK == OBS_DIM + 1
    assert {k: v for k, v in two["fields"].items() if k != "acked"} == layout()["fields"]
    plain = FormationBatch(sc, 2)
    acked = FormationBatch(sc.replace(channel={"kind": "bernoulli", "p_loss": 1.0, "ack": True}), 2)
    assert plain.obs_dim == OBS_DIM and acked.obs_dim == OBS_DIM_ACK
    o1 = plain.reset(seed=0)
    o2 = acked.reset(seed=0)
    assert o1.shape[-1] == OBS_DIM and o2.shape[-1] == OBS_DIM_ACK
    np.testing.assert_array_equal(o2[..., OBS_DIM], np.float32(np.log1p(1.0)))  # t = 0: everyone received
    obs, *_ = acked.step(np.ones((2, sc.N), dtype=bool))  # every message lost: nobody holds the latest
    np.testing.assert_array_equal(obs[..., OBS_DIM], 0.0)
    # over a perfect channel with acks, every message is acknowledged
    sim = BatchSimulator(sc.replace(channel={"ack": True}), 1, per_edge=True)
    sim.reset(seed=0)
    sim.step(np.ones((1, sc.N), dtype=bool))
    np.testing.assert_array_equal(local_observations(sim, "none")[..., OBS_DIM], 1.0)


def _fake_policy(tmp_path, ack):
    """A copy of a shipped learned policy, its input widened to layout 2 when ``ack``."""
    import json

    from etc_marl.baselines import shipped
    from etc_marl.core.observation import layout

    src = next(p for p in __import__("pathlib").Path(shipped.__file__).parent.glob("di-formation-eta*.npz"))
    meta = json.loads(src.with_suffix(".json").read_text())
    with np.load(src) as z:
        arrays = dict(z)
    if ack:
        arrays["W0"] = np.concatenate([arrays["W0"], np.zeros((arrays["W0"].shape[0], 1))], axis=1)
        meta["obs_layout"] = layout(ack=True)
    dst = tmp_path / ("acked.npz" if ack else "plain.npz")
    np.savez(dst, **arrays)
    dst.with_suffix(".json").write_text(json.dumps(meta))
    return dst


def test_a_policy_trained_with_acks_is_refused_without_them(tmp_path):
    from etc_marl.baselines.learned import LearnedPolicy
    from etc_marl.core.observation import local_observations

    sc = preset("di-formation")
    with_acks = sc.replace(channel={"kind": "bernoulli", "p_loss": 0.2, "ack": True})
    pol = LearnedPolicy(_fake_policy(tmp_path, ack=True))
    with pytest.raises(ValueError, match="obs_layout"):
        pol.reset(1, sc)
    pol.reset(1, with_acks)
    old = LearnedPolicy(_fake_policy(tmp_path, ack=False))  # a layout-1 policy reads the prefix of layout 2
    old.reset(1, with_acks)
    sim = BatchSimulator(with_acks, 1)
    sim.reset(seed=0)
    obs = local_observations(sim, old.meta["obs_normalization"])
    np.testing.assert_array_equal(old(obs), pol(obs))  # the added input's weights are zero


def test_the_renderer_marks_lost_deliveries():
    from etc_marl.envs.render import FormationRenderer

    sc = preset("di-formation")
    sim = BatchSimulator(sc.replace(channel={"kind": "bernoulli", "p_loss": 0.5}), 1)
    sim.reset(seed=0)
    sim.step(np.ones((1, sc.N), dtype=bool))
    assert sim.lost.any()
    r = FormationRenderer(sim)
    img = r.frame(0)
    labels = [t.get_text() for t in r.ax.get_legend().get_texts()]
    assert "lost delivery" in labels
    orange = np.all(np.abs(img.astype(int) - np.array([255, 165, 0])) < 30, axis=-1)
    assert orange.sum() > 50
    assert sim.lost_deliveries().sum() == sim.lost.sum()


def test_the_event_raster_marks_lost_deliveries():
    from matplotlib.figure import Figure

    from etc_marl.analysis.episodes import run_episodes
    from etc_marl.analysis.plots import _draw_raster

    sc = preset("di-formation").replace(T=0.5, channel={"kind": "bernoulli", "p_loss": 0.3})
    roll = run_episodes("periodic:5", sc, 0)
    assert roll.lost.shape == roll.broadcast.shape and roll.lost.sum() > 0
    assert not (roll.lost.astype(bool) & ~roll.broadcast).any()  # only a sent message can be lost
    ax = Figure().add_subplot(111)
    _draw_raster(ax, roll, 0)
    crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert sum(ln.get_xdata().size for ln in crosses) == int((roll.lost[:, 0] > 0).sum())
    plain = run_episodes("periodic:5", preset("di-formation").replace(T=0.5), 0)
    assert plain.lost.sum() == 0


def test_compare_takes_the_channel_through_the_family(tmp_path, capsys):
    import json

    from etc_marl.cli import main
    from etc_marl.scenario.families import family

    d = family("di-formation-family").to_dict()
    d.update(T={"choice": [0.2, 0.3]}, formation={"polygon": {"N": [3, 4], "side": 2.0}}, name="deaf")
    d["channel"] = {"kind": "bernoulli", "p_loss": 1.0}
    path = tmp_path / "deaf.json"
    path.write_text(json.dumps(d))
    argv = ["compare", "--scenario", str(path), "--draws", "3", "--policies", "analytic,periodic", "--json"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    records = json.loads(capsys.readouterr().out)["records"]
    # nothing gets through after t = 0, so every schedule flies the formation always-broadcast flies
    assert len(records) > 5
    for r in records:
        assert r["P_T_rel_always"] == pytest.approx(1.0, rel=1e-12), r["label"]
    assert len({r["r_com"] for r in records}) > 3  # though they sent different numbers of messages


def test_the_environments_take_a_channel_and_widen_their_spaces_for_acks():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import etc_marl  # noqa: F401  (registers the environments)
    from etc_marl.core.observation import OBS_DIM, OBS_DIM_ACK
    from etc_marl.envs import formation_v0

    sc = preset("di-formation").replace(T=0.3, channel={"kind": "bernoulli", "p_loss": 0.3, "ack": True})
    env = gym.make("etc_marl/Formation-v0", scenario=sc)
    assert env.observation_space.shape == (sc.N * OBS_DIM_ACK,)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (sc.N * OBS_DIM_ACK,)
    par = formation_v0.parallel_env(scenario=sc.replace(channel={"kind": "bernoulli", "p_loss": 0.3}))
    obs, _ = par.reset(seed=0)
    assert all(o.shape == (OBS_DIM,) for o in obs.values())
    assert par.core.sim.per_edge  # a lossy channel without acks: layout 1, per-edge estimates
