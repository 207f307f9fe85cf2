"""The double integrator's slot with the episodes innermost (etc_marl.core.kernels_soa, D56) against the present
kernel (kernels.slot_serial_di / slot_parallel_di), bit for bit, through BatchSimulator.

Each case runs two simulators of the same batch and seed side by side: one whose SoA slot is switched off (the
present kernel, as before D56) and one that dispatches to it; every slot both get the same decisions and must
produce the same bits in every state and output array. A counter on the SoA entry point checks that the SoA slot
did run (a test whose fast path silently fell back would compare the present kernel with itself).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _kernel_compare import ARRAYS, CountedRuns, assert_same, bits, random_decisions, theorem1

from etc_marl import BatchSimulator, preset
from etc_marl.core import kernels_soa as soa
from etc_marl.scenario.schema import Reference


def _pair(scenario, B=None, *, parallel=False, bound=None, seed=7):
    kw = {"parallel": parallel} if bound is None else {"parallel": parallel, "bound": bound}
    ref = BatchSimulator(scenario, B, **kw)
    fast = BatchSimulator(scenario, B, **kw)
    assert fast._soa is not None  # a DI batch of >= SOA_MIN_B episodes tries the SoA slot
    ref._soa = None  # the present kernel only
    fast._soa = CountedRuns(fast._soa)
    ref.reset(seed=seed)  # reset runs slot 0 (every agent sends)
    fast.reset(seed=seed)
    assert_same(ref, fast, "reset")
    return ref, fast


def _run(ref, fast, decide, slots=None):
    """Step both until the end (or ``slots`` slots) with the same decisions; compare after each slot. Returns the
    slots stepped (the SoA slot ran one more: reset's slot 0)."""
    k = 0
    while not ref.done and (slots is None or k < slots):
        bc = decide(ref, k)
        assert np.array_equal(bc, decide(fast, k))
        ref.step(bc)
        fast.step(bc)
        assert_same(ref, fast, f"slot {k}")
        k += 1
    return k


def _di(name="di-formation", **changes):
    sc = preset(name)
    return dataclasses.replace(sc, **changes) if changes else sc


@pytest.mark.parametrize("estimator", ["accurate", "constant"])
def test_formationtheorem1(estimator):
    # one full chunk and a chunk of 6 (the padding lanes must never leak into the episodes)
    ref, fast = _pair(_di(estimator=estimator), soa.LANES + 6)
    n = _run(ref, fast, theorem1)
    assert fast._soa.ran == n + 1 and n > 100


def test_tracking_random_broadcasts():
    ref, fast = _pair(_di("di-tracking", estimator="accurate"), 40)
    n = _run(ref, fast, random_decisions(1))
    assert fast._soa.ran == n + 1 and ref.eps0.max() > 0.0


def test_position_mode_adaptation_projection():
    sc = preset("di-tracking")
    sc = dataclasses.replace(
        sc,
        estimator="accurate",
        reference=Reference(kind="paper", mode="position"),
        gains=dataclasses.replace(sc.gains, gamma=0.5, projection=True),
    )
    ref, fast = _pair(sc, 33)
    n = _run(ref, fast, theorem1, slots=120)
    assert fast._soa.ran == n + 1
    # adaptation moved θ̄ and the projection held it in A4's box
    th = ref.theta_bar
    assert np.ptp(th) > 0.0 and (th >= ref.theta_min - 1e-15).all() and (th <= ref.theta_max + 1e-15).all()


def test_per_episode_missions_manoeuvres_and_processes():
    # one graph, each episode its own start, manoeuvre (Lissajous or legs), true θ, D_max and perturbation law
    base = _di("di-tracking", estimator="accurate")
    rng = np.random.default_rng(3)
    missions = []
    for b in range(35):
        if b % 2:
            ref_b = Reference(kind="lissajous", amplitude_x=4.0 + b % 5, omega_x=0.3 + 0.01 * b)
        else:
            ref_b = Reference(kind="legs", speed=1.0 + 0.1 * (b % 7), turn_angle=0.5 + 0.05 * b)
        starts = tuple(tuple(float(v) for v in row) for row in rng.uniform(-6, 6, (base.N, 2)))
        process = ("iid", "gusts", "ou")[b % 3]
        missions.append(
            dataclasses.replace(
                base,
                reference=ref_b,
                initial_positions=starts,
                theta_scale=tuple(float(v) for v in rng.uniform(0.9, 1.1, base.N)),
                allow_outside_theorem=True,  # the batch's shared k_M is θ_nominal's
                perturbation=dataclasses.replace(base.perturbation, dmax=float(2 + b % 9), process=process),
            )
        )
    ref, fast = _pair(missions)
    n = _run(ref, fast, theorem1, slots=150)
    assert fast._soa.ran == n + 1


def test_unperturbed():
    sc = _di(estimator="accurate", perturbation=dataclasses.replace(preset("di-formation").perturbation, dmax=0.0))
    ref, fast = _pair(sc, soa.SOA_MIN_B)
    n = _run(ref, fast, random_decisions(2), slots=60)
    assert fast._soa.ran == n + 1


def test_divergent_episodes():
    # some episodes pushed out of a low bound by large perturbations, at different slots: the slot where one
    # leaves it runs on the SoA path (restored lane by lane, its outputs at t₀), the following ones on the present
    # kernel (a diverged episode no longer qualifies)
    base = _di(estimator="accurate")
    missions = [
        dataclasses.replace(base, perturbation=dataclasses.replace(base.perturbation, dmax=300.0 * (1 + b)))
        if b % 4 == 1
        else base
        for b in range(34)
    ]
    ref, fast = _pair(missions, bound=60.0, seed=11)
    diverged_at = None
    k = 0
    while not ref.done and k < 200:
        bc = ref.trigger()
        ran = fast._soa.ran
        ref.step(bc)
        fast.step(bc)
        assert_same(ref, fast, f"slot {k}")
        if diverged_at is None and ref.diverged.any():
            diverged_at = k
            assert fast._soa.ran == ran + 1  # the divergence happened in a SoA slot
        k += 1
    assert diverged_at is not None and fast._soa.ran == diverged_at + 2 and diverged_at + 1 < k
    assert 1 < ref.diverged.sum() < ref.B


def test_threaded_chunks():
    ref, fast = _pair(_di("di-tracking", estimator="accurate"), 70, parallel=True)
    n = _run(ref, fast, theorem1, slots=80)
    assert fast._soa.ran == n + 1


def test_not_qualifying_batches_are_left_untouched():
    # the SoA entry point returns False, writing nothing, for a batch that does not share its graph, its clock or
    # its activity; BatchSimulator then runs the present kernel
    sim = BatchSimulator(_di(estimator="accurate"), 40, parallel=False)
    sim.reset(seed=0)
    sim.step(sim.trigger())
    before = {name: getattr(sim, name).copy() for name in ARRAYS}

    def attempt(active):
        pert = sim._k_drawn if sim._perturbed else sim._k_unperturbed
        args = (sim._k_episodes, sim.trigger(), active, pert, sim._k_missions, sim._k_graphs, sim._k_params)
        return soa.slot_serial(*args, sim._soa_scratch, sim._k_outputs)

    some = np.ones(40, dtype=np.bool_)
    some[3] = False
    assert not attempt(some)
    sim.slots[5] += 1  # another clock
    assert not attempt(np.ones(40, dtype=np.bool_))
    sim.slots[5] -= 1
    K = np.array(preset("di-formation").K)
    K[0, 3] = K[3, 0] = 0.0  # another graph for episode 9
    sim.graphs.put(np.array([9]), type(sim.graphs).from_K(K[None]))
    assert not attempt(np.ones(40, dtype=np.bool_))
    for name in ARRAYS:
        assert np.array_equal(bits(getattr(sim, name)), bits(before[name])), name


def test_small_batches_and_the_ship_do_not_try_it():
    assert BatchSimulator(preset("di-formation"), soa.SOA_MIN_B - 1)._soa is None
    assert BatchSimulator(preset("ss-formation"), 64)._soa is None


@pytest.mark.parametrize("estimator", ["accurate", "constant"])
@pytest.mark.parametrize("gamma", [0.0, 0.5])
def test_a_simulator_runs_its_cases_entry_point_and_another_cases_refuses(estimator, gamma):
    """Each case (estimator, γ ≠ 0) has entry points that compile its right-hand side alone; the simulator takes
    its own case's, which equal the generic entry point bit for bit; another case's return False, touching
    nothing (its loops are not this batch's)."""
    sc = _di(estimator=estimator)
    sc = dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, gamma=gamma))
    case = (estimator == "accurate", gamma != 0.0)
    sims = [BatchSimulator(sc, 40, parallel=False) for _ in range(2)]
    assert sims[0]._soa is soa.CASE_KERNELS[case][0]
    for sim in sims:
        sim.reset(seed=4)

    def args(sim):
        pert = sim._k_drawn if sim._perturbed else sim._k_unperturbed
        head = (sim._k_episodes, sim.trigger(), np.ones(40, dtype=np.bool_), pert, sim._k_missions, sim._k_graphs)
        return (*head, sim._k_params, sim._soa_scratch, sim._k_outputs)

    for other, kernels in soa.CASE_KERNELS.items():
        if other != case:
            before = {name: getattr(sims[0], name).copy() for name in ARRAYS}
            assert not kernels[0](*args(sims[0]))
            for name in ARRAYS:
                assert np.array_equal(bits(getattr(sims[0], name)), bits(before[name])), (other, name)
    for _ in range(5):
        assert soa.slot_serial(*args(sims[0])) and sims[1]._soa(*args(sims[1]))
        for name in ARRAYS:
            assert np.array_equal(bits(getattr(sims[0], name)), bits(getattr(sims[1], name))), name
