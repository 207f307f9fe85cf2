"""Every env form answers every invalid action with the one error of ``etc_marl.envs.actions``.

A seeded set of action probes — NaN, ±inf, strings, bytes, complex numbers, None, containers, wrong shapes and
dtypes, out-of-range values, bools where η is expected, floats where a decision is expected, dicts with
missing, unknown or extra agents — goes to every form (PettingZoo ParallelEnv and AEC ``env()``, Gymnasium
env and vector env, the SB3 VecEnv with unit and raw η, and FormationBatch.check_actions) in both action
modes. Each invalid probe must raise :class:`ActionError` (a ValueError) with the message shape
``action of <agent>: got <value>, expected <space>`` (``actions: …`` for the batch as a whole), name the agent
whose action the probe corrupted and show its value, and leave the episode unchanged; valid actions — also
unusual ones (bool decisions, integer or float16 η, lists, a trailing axis of 1) — must still step.
"""

import re

import numpy as np
import pytest

import etc_marl
from etc_marl.envs import ActionError, formation_v0
from etc_marl.envs.core import FormationBatch
from etc_marl.envs.gym_env import FormationGymEnv, FormationVectorEnv

SHORT = etc_marl.preset("di-formation").replace(T=0.3)
N = SHORT.N
B = 2
SEED = 20_240
MODES = ("broadcast", "eta")
SUBJECT = r"(agent_\d+|'[^']*'|-?\d+|agent \d+( of episode \d+)?( \(sub-env \d+\))?)"
MESSAGE = re.compile(rf"^(actions|action of {SUBJECT}): got .+, expected .+$", re.S)
SPACES = ("Discrete(2)", "Box(", "MultiBinary", "a dict agent", "no action")

# bad values for one agent's action
BAD_BROADCAST = [
    np.nan,
    np.inf,
    -np.inf,
    2,
    -1,
    7,
    2**70,
    0.0,
    1.0,
    0.5,
    np.float32(1.0),
    np.float64(0.0),
    "1",
    "x",
    b"0",
    1 + 0j,
    1j,
    None,
    np.int64(3),
    np.uint8(255),
    {},
    [0],
    (1,),
    {0, 1},
    object(),
]
BAD_ETA = [
    np.nan,
    np.inf,
    -np.inf,
    1e30,
    "1.0",
    "",
    b"1",
    1j,
    2 + 0j,
    None,
    True,
    False,
    np.bool_(True),
    np.float32(np.nan),
    {},
    {"eta": 1.0},
    [1.0, 2.0],
    object(),
]


def shown(bad) -> str | None:
    """The text the message must hold for a bad scalar; None for a container (refused as a whole or shown as
    the form sees it)."""
    if isinstance(bad, np.generic):
        bad = bad.item()
    if isinstance(bad, bool | int | complex | str | bytes) or bad is None:
        return repr(bad)
    if isinstance(bad, float):
        return repr(bad) if np.isfinite(bad) else str(bad)
    return None


class Form:
    """One env form in one action mode. ``size`` agents' actions per step, given as a flat list of values
    ``as_action`` turns into the form's action; ``subject(k)`` is how the error names the k-th."""

    name = ""
    size = N

    def __init__(self, mode: str):
        self.mode = mode

    def low(self) -> float:
        return 0.0

    def high(self) -> float:
        return float(self.core.eta_max)

    def value(self, rng):
        if self.mode == "broadcast":
            return int(rng.integers(2))
        return float(rng.uniform(self.low(), self.high()))

    def values(self, rng) -> list:
        return [self.value(rng) for _ in range(self.size)]

    def bad_values(self) -> list:
        if self.mode == "broadcast":
            return BAD_BROADCAST
        low, high = self.low(), self.high()
        return [*BAD_ETA, low - 0.5, low - 1e-3, low - 1.0, high * 1.01 + 1e-3, high + 1.0, -1e30]

    def snapshot(self) -> tuple:
        sim = self.core.sim
        return sim.X.copy(), sim.slots.copy(), self.core.steps.copy(), sim.messages.copy()


class Parallel(Form):
    name = "parallel"

    def __init__(self, mode):
        super().__init__(mode)
        self.env = formation_v0.parallel_env(scenario=SHORT, action_mode=mode)
        self.core = self.env.core
        self.env.reset(seed=SEED)

    def one(self, v, wrap: bool = True):
        """One agent's valid η as the space's (1,) float32 array; bad values as given."""
        return np.array([v], np.float32) if wrap and self.mode == "eta" else v

    def as_action(self, values, k=None):
        return {a: self.one(v, i != k) for i, (a, v) in enumerate(zip(self.env.possible_agents, values, strict=True))}

    def step(self, action):
        self.env.step(action)
        if not self.env.agents:
            self.env.reset()

    def subject(self, k):
        return f"agent_{k}"

    def whole_probes(self, rng):
        """(description, action, subject or None)."""
        valid = self.as_action(self.values(rng))
        missing = {a: v for a, v in valid.items() if a != "agent_4"}
        shape = np.zeros(2, np.int64) if self.mode == "broadcast" else np.ones((1, 2), np.float32)
        yield "list instead of a dict", list(valid.values()), None
        yield "None instead of a dict", None, None
        yield "array instead of a dict", np.zeros(N, np.int64), None
        yield "missing agent", missing, "agent_4"
        yield "no agent at all", {}, "agent_0"
        yield "unknown agent", {**valid, "agent_9": valid["agent_0"]}, "'agent_9'"
        yield "integer key", {**valid, 3: valid["agent_3"]}, "3"
        yield "only an unknown agent", {"agent_6": valid["agent_0"]}, "'agent_6'"
        yield "wrong shape", {**valid, "agent_2": shape}, "agent_2"
        yield "wrong dtype", {**valid, "agent_5": np.array(["1"])}, "agent_5"
        yield "2-d array", {**valid, "agent_1": np.zeros((1, 1, 1))}, "agent_1"


class AEC(Parallel):
    """formation_v0.env(): a probe is one agent's turn; the agents before it in the cycle have acted validly."""

    name = "aec"

    def __init__(self, mode):
        Form.__init__(self, mode)
        self.env = formation_v0.env(scenario=SHORT, action_mode=mode)
        self.core = self.env.unwrapped.core
        self.env.reset(seed=SEED)

    def turn(self, bad, k, rng) -> ActionError:
        for _ in range(k):
            self.env.step(self.one(self.value(rng)))
        stored = self.snapshot()
        with pytest.raises(ActionError) as err:
            self.env.step(bad)
        assert self.env.agent_selection == f"agent_{k}", "the turn must stay with the agent"
        assert all(np.array_equal(x, y) for x, y in zip(stored, self.snapshot(), strict=True))
        self.cycle(rng, start=k)  # the env still steps
        return err.value

    def cycle(self, rng, start=0):
        for _ in range(start, N):
            self.env.step(self.one(self.value(rng)))
        if all(self.env.terminations.values()) or all(self.env.truncations.values()):
            for _ in range(N):
                self.env.step(None)
            self.env.reset()

    def whole_probes(self, rng):
        shape = np.zeros(2, np.int64) if self.mode == "broadcast" else np.ones((1, 2), np.float32)
        yield "wrong shape", shape, 0
        yield "wrong dtype", np.array(["1"]), 0
        yield "a dict", {"agent_0": 1}, 0
        yield "2-d array", np.zeros((1, 1, 1)), 0


class Gym(Form):
    name = "gym"

    def __init__(self, mode):
        super().__init__(mode)
        self.env = FormationGymEnv(SHORT, action_mode=mode)
        self.core = self.env.core
        self.env.reset(seed=SEED)

    shape_probes = ((N + 1,), (N - 1,), (), (1, N), (N, 2), (0,))

    def fmt(self, flat: np.ndarray) -> np.ndarray:
        """A flat array of ``size`` values in the form's shape."""
        return flat

    def as_action(self, values, k=None):
        return list(values)

    def step(self, action):
        _, _, term, trunc, _ = self.env.step(action)
        if term or trunc:
            self.env.reset()

    def subject(self, k):
        return f"agent {k}"

    def typed(self, rng) -> np.ndarray:
        return self.fmt(np.array(self.values(rng), np.int8 if self.mode == "broadcast" else np.float32))

    def whole_probes(self, rng):
        valid = self.typed(rng)
        for shape in self.shape_probes:
            yield f"shape {shape}", np.zeros(shape, valid.dtype), None
        yield "ragged", [[0, 0], [0]], None
        yield "a dict", {"agent_0": 0}, None
        yield "None", None, None
        yield "a string", "0" * self.size, None
        # every entry has the wrong type: the first is named
        yield "complex array", valid.astype(np.complex64), self.subject(0)
        yield "string array", valid.astype("U8"), self.subject(0)
        yield "bytes array", valid.astype("S1"), self.subject(0)
        yield "datetime array", np.zeros(valid.shape, "datetime64[s]"), self.subject(0)
        if self.mode == "broadcast":
            yield "float array of 0/1", valid.astype(np.float64), self.subject(0)
        else:
            yield "bool array", np.ones(valid.shape, np.bool_), self.subject(0)
        if self.mode == "eta":  # (in broadcast mode the first entry of a float array is refused already)
            k = int(rng.integers(self.size))
            a = valid.astype(np.float64).reshape(-1)
            a[k] = np.nan
            yield "one NaN in a float64 array", self.fmt(a).reshape(valid.shape), self.subject(k)

    def valid_extras(self, rng):
        v = np.array(self.values(rng))
        if self.mode == "broadcast":
            for dtype in (np.bool_, np.uint8, np.int8, np.int64):
                yield self.fmt(v.astype(dtype))
            yield self.as_action([bool(x) for x in v])
            yield self.fmt(v.astype(np.int64).astype(object))
        else:
            yield self.fmt(v.astype(np.float16).clip(np.float16(self.low()), np.float16(self.high())))
            yield self.fmt(np.clip(np.rint(v), np.ceil(self.low()), np.floor(self.high())).astype(np.int64))
            yield self.fmt(v.astype(np.float64))
            yield self.as_action(list(v))
            yield self.fmt(v)[..., None] if self.fmt(v).shape[-1] != 1 else self.fmt(v)[..., 0]


class Vector(Gym):
    name = "vector"
    size = B * N
    shape_probes = ((B * N,), (B, N + 1), (B + 1, N), (N,), (), (B, N, 2))

    def __init__(self, mode):
        Form.__init__(self, mode)
        self.env = FormationVectorEnv(B, SHORT, action_mode=mode)
        self.core = self.env.core
        self.env.reset(seed=SEED)

    def fmt(self, flat):
        return flat.reshape(B, N)

    def as_action(self, values, k=None):
        return [list(values[b * N : (b + 1) * N]) for b in range(B)]

    def step(self, action):
        self.env.step(action)

    def subject(self, k):
        b, i = divmod(k, N)
        return f"agent {i} of episode {b}"


class Batch(Vector):
    """FormationBatch.check_actions: what the evaluation and the baselines step through."""

    name = "batch"

    def __init__(self, mode):
        Form.__init__(self, mode)
        self.core = FormationBatch(SHORT, B, action_mode=mode)
        self.core.reset(SEED)

    def step(self, action):
        _, _, term, trunc = self.core.step(self.core.check_actions(action))
        if (term | trunc).any():
            self.core.reset(SEED)


class SB3(Vector):
    name = "sb3"
    unit = True

    def __init__(self, mode):
        pytest.importorskip("stable_baselines3")
        from etc_marl.envs.sb3 import SharedPolicyVecEnv

        Form.__init__(self, mode)
        self.env = SharedPolicyVecEnv(SHORT, num_envs=B, action_mode=mode, unit_eta=self.unit)
        self.core = self.env.core
        self.env.seed(SEED)
        self.env.reset()

    @property
    def shape_probes(self):
        extra = (B * N, 1) if self.mode == "broadcast" else (B * N, 1, 1)
        return ((B, N), (B * N + 1,), (B * N, 2), (), (1, B * N), extra)

    def low(self):
        return -1.0 if self.unit and self.mode == "eta" else 0.0

    def high(self):
        return 1.0 if self.unit and self.mode == "eta" else float(self.core.eta_max)

    def fmt(self, flat):
        return flat if self.mode == "broadcast" else flat[:, None]

    def as_action(self, values, k=None):
        return list(values) if self.mode == "broadcast" else [[v] for v in values]

    def subject(self, k):
        return f"{super().subject(k)} (sub-env {k})"


class SB3Raw(SB3):
    name = "sb3-raw"
    unit = False


FORMS = [Parallel, AEC, Gym, Vector, Batch, SB3, SB3Raw]


def probes(form: Form, rng):
    """The invalid probes of a form: (description, action or the bad value, agent index or subject or None,
    text the message must show or None)."""
    for bad in form.bad_values():
        k = int(rng.integers(form.size))
        if isinstance(form, AEC):
            yield f"agent {k} = {bad!r}", bad, k, shown(bad)
            continue
        values = form.values(rng)
        values[k] = bad
        yield f"agent {k} = {bad!r}", form.as_action(values, k), k, shown(bad)
    for desc, action, subject in form.whole_probes(rng):
        yield desc, action, subject, None


def check_message(err: ActionError, subject: str | None, text: str | None) -> None:
    msg = str(err)
    assert isinstance(err, ValueError) and MESSAGE.match(msg), msg
    if subject is not None:
        assert msg.startswith(f"action of {subject}: got "), (subject, msg)
    if text is not None:
        assert text in msg.split(", expected ", 1)[0], (text, msg)
    assert any(s in msg.split(", expected ", 1)[1] for s in SPACES), msg


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("form_cls", FORMS, ids=lambda c: c.name)
def test_invalid_actions_raise_the_one_error(form_cls, mode):
    form = form_cls(mode)
    rng = np.random.default_rng([SEED, FORMS.index(form_cls), MODES.index(mode)])
    count = 0
    for desc, action, who, text in probes(form, rng):
        # a scalar's probe names the agent; a container may be refused as a whole (ragged) or named
        subject = (
            form.subject(who)
            if isinstance(who, int) and (text is not None or isinstance(form, Parallel))
            else (who if not isinstance(who, int) else None)
        )
        if isinstance(form, AEC):
            err = form.turn(action, who, rng)
        else:
            before = form.snapshot()
            with pytest.raises(ActionError) as info:
                form.step(action)
            err = info.value
            assert all(np.array_equal(x, y) for x, y in zip(before, form.snapshot(), strict=True)), desc
        check_message(err, subject, text)
        count += 1
        if count % 4 == 0:  # valid actions still step
            if isinstance(form, AEC):
                form.cycle(rng)
            else:
                form.step(form.as_action(form.values(rng)))
    assert count >= 20


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("form_cls", [Gym, Vector, Batch, SB3, SB3Raw], ids=lambda c: c.name)
def test_unusual_valid_actions_step(form_cls, mode):
    form = form_cls(mode)
    rng = np.random.default_rng([SEED, 1, MODES.index(mode)])
    for action in form.valid_extras(rng):
        slots = form.core.sim.slots.copy()
        form.step(action)
        moved = form.core.sim.slots
        assert np.all((moved == slots + 1) | (moved == 1)), f"{action!r} did not step"  # 1: just reset


def test_the_probes_number_at_least_200():
    total = 0
    for form_cls in FORMS:
        for mode in MODES:
            total += sum(1 for _ in probes(form_cls(mode), np.random.default_rng(0)))
    assert total >= 200, total
