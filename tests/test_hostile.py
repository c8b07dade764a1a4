"""Hostile input, class by class (issue #13): sizes that cannot be allocated, panics, hangs,
non-finite outputs, render memory, threads and pickling, buffer shapes and restored states,
the messages of refusals, and the command line's user errors.

Each class tries many values of its kind, not only the example that found it.
"""

from __future__ import annotations

import copy
import pickle
import re
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roller_racer import (
    BangBangFeedback,
    NSharpGait,
    RollerRacerEnv,
    RollerRacerGoalEnv,
    RollerRacerGoalVectorEnv,
    RollerRacerVectorEnv,
    SinusoidGait,
    StrokeGait,
    _core,
    analysis,
)
from roller_racer.env import ENV_DEFAULTS, GOAL_DEFAULTS
from roller_racer.gaits import TabulatedGait
from roller_racer.goal_env import GOAL_ENV_DEFAULTS
from roller_racer.lab.cli import main as cli_main
from roller_racer.sb3 import RollerRacerVecEnv

from extras import need

nan, inf = float("nan"), float("inf")
BASE = _core.default_params()
EXE = Path(sys.executable).parent / "roller-racer"

# --- 1. sizes that cannot be allocated; panics -------------------------------------------

HUGE = [2**40, 2**44, 2**48, 2**52, 2**56, 2**60, 2**62, 2**63 - 1, 2**63, 2**64 - 1]
MAKERS = {
    "core": lambda n: _core.BatchCore(n, 0),
    "vector": lambda n: RollerRacerVectorEnv(num_envs=n),
    "goal_vector": lambda n: RollerRacerGoalVectorEnv(num_envs=n),
    "sb3": lambda n: RollerRacerVecEnv(n),
}


@pytest.mark.parametrize("n", HUGE + [2**64, 2**70])
@pytest.mark.parametrize("where", list(MAKERS))
def test_a_size_that_cannot_be_allocated_is_a_value_error_naming_it(where, n):
    # before the fix 2**40 envs aborted the process (a failed allocation) and 2**64 raised
    # OverflowError; now nothing is allocated and the refusal names num_envs
    with pytest.raises(ValueError, match="num_envs"):
        MAKERS[where](n)


@settings(max_examples=40, deadline=None)
@given(st.text(min_size=0, max_size=40))
def test_a_panic_in_the_kernel_is_a_runtime_error_naming_it(message):
    # pyo3 would raise PanicException, a BaseException that `except Exception` misses
    with pytest.raises(RuntimeError) as e:
        _core._panic(message)
    assert "panicked" in str(e.value) and message in str(e.value)
    assert isinstance(e.value, Exception)


# --- 2. hangs ----------------------------------------------------------------------------

VIEWS = [
    (cx, cy, w)
    for cx in (0.0, 1e17, -1e17, 1e300, -1e300)
    for cy in (0.0, 1e17, 1e300)
    for w in (1e-300, 1e-6, 1.0, 1e6, 1e300)
]


def test_every_view_renders_in_bounded_time():
    """Far-away or huge views made the grid loop spin for ever (adding 0.1 to 1e17 leaves
    it unchanged); they run in a subprocess so that a hang fails the test."""
    code = f"""
import numpy as np
from roller_racer import _core
core = _core.BatchCore(1, 0)
for cx, cy, w in {VIEWS!r}:
    f = core.render(0, np.zeros((3, 2)), cx, cy, w, 64, 48)
    assert f.shape == (48, 64, 3), f.shape
print("ok", {len(VIEWS)})
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("ok"), r.stderr[-2000:]


@pytest.mark.parametrize("substeps", [10_001, 2**31, 2**32 - 1, 2**40])
def test_a_substep_count_that_would_hang_the_step_is_refused(substeps):
    # 2**31 substeps per step ran for minutes with the GIL released (uninterruptible)
    with pytest.raises(ValueError, match="substeps"):
        RollerRacerEnv(substeps=substeps)


# --- 3. non-finite outputs ---------------------------------------------------------------

log10 = st.floats(-12, 12)


@st.composite
def extreme_config(draw):
    """Accepted-looking configurations with extreme values: friction, dt, masses and
    inertias, geometry, reset noise, control cost."""
    kw = {}
    scale = {k: 10 ** draw(log10) for k in BASE if draw(st.booleans()) and draw(st.booleans())}
    if scale:
        kw["params"] = {k: BASE[k] * s for k, s in scale.items()}
    if draw(st.booleans()):
        kw["dt"] = 10 ** draw(st.floats(-9, 3))
    if draw(st.booleans()):
        kw["reset_noise_scale"] = 10 ** draw(st.floats(-3, 300))
    if draw(st.booleans()):
        kw["ctrl_cost_weight"] = 10 ** draw(st.floats(-3, 308))
    return kw


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(extreme_config(), st.integers(0, 2**32))
def test_outputs_are_finite_in_float32_or_the_step_is_a_numerical_failure(kw, seed):
    try:
        env = RollerRacerVectorEnv(num_envs=4, max_episode_steps=None, **kw)
    except ValueError:
        return  # refused, naming what is wrong (class 7)
    before = env.get_state()
    try:
        obs, _ = env.reset(seed=seed)
    except ValueError as e:
        # a reset that cannot produce a state finite in float32 is refused, changing nothing
        assert "reset_noise_scale" in str(e)
        assert env.get_state() == before
        return
    assert np.isfinite(obs).all()
    for k in range(40):
        a = np.full((4, 1), 1.0 if k % 10 < 5 else -1.0, np.float32)
        obs, r, term, trunc, info = env.step(a)
        finite = (
            np.isfinite(obs).all(axis=1)
            & np.isfinite(r.astype(np.float32))
            & np.isfinite(info["speed"].astype(np.float32))
        )
        assert np.all(finite | term), (kw, k)
        # an episode ends only on a numerical failure, which says so
        assert np.array_equal(term, info["numerical_failure"])
        assert np.isfinite(obs).all()  # the last finite state is kept and observed


def test_a_refused_reset_changes_nothing():
    env = RollerRacerEnv(reset_noise_scale=1e200)
    state = env.get_state()
    with pytest.raises(ValueError, match="reset_noise_scale"):
        env.reset()
    assert env.get_state() == state


DERIVED = [
    ({"b1": 1e200}, "b1^2 k1 + b2^2 k2"),
    ({"b2": 1e160, "k2": 1e10}, "b1^2 k1 + b2^2 k2"),
    ({"m2": 1e200, "c1": 1e200}, "J1"),
    ({"I1": 1e308, "I2": 1e308}, "J1"),
    ({"m1": 1e300, "a1": 1e10}, "J1"),
    ({"c1": 1e155, "c2": 1e155, "m1": 1e10}, "J1"),
]


@pytest.mark.parametrize("params, name", DERIVED)
def test_parameters_whose_derived_quantities_overflow_are_refused_naming_them(params, name):
    with pytest.raises(ValueError, match=re.escape(name)):
        RollerRacerEnv(params=params)


# --- 4. memory: the render trace exists only for rendering -------------------------------


@pytest.mark.parametrize("mode, expect", [(None, 0), ("rgb_array", 4096 * 2 * 8)])
def test_the_render_trace_is_allocated_only_with_a_render_mode(mode, expect):
    n = 64
    for env in (
        RollerRacerEnv(render_mode=mode),
        RollerRacerVectorEnv(num_envs=n, render_mode=mode),
        RollerRacerVecEnv(n, render_mode=mode),
    ):
        envs = getattr(env, "num_envs", 1)
        assert env._batch.renderer._trace.nbytes == envs * expect


# --- 5. threads and pickling -------------------------------------------------------------


def test_a_step_of_one_env_from_two_threads_returns_that_steps_outputs():
    """Each thread steps the same env with its own action; the control cost tells which
    action a step's info belongs to. Before the env serialised its steps, a reward could be
    paired with the other thread's info."""
    w = 0.5
    env = RollerRacerEnv(ctrl_cost_weight=w, reset_noise_scale=0.0)
    env.reset(seed=0)
    actions = (0.3, -0.7)
    wrong: list[tuple] = []
    count = [0, 0]

    def hammer(i: int) -> None:
        a = np.array([actions[i]], np.float32)
        expected_ctrl = -w * float(a[0]) ** 2
        for _ in range(3000):
            _, r, term, _, info = env.step(a)
            count[i] += 1
            if term:
                continue
            if info["reward_ctrl"] != expected_ctrl or r != info["reward_forward"] + expected_ctrl:
                wrong.append((i, r, info))

    threads = [threading.Thread(target=hammer, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not wrong, wrong[:3]
    assert env.state_dict()["steps"] == sum(count) == 6000


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
@pytest.mark.parametrize("kw", [{}, {"domain_randomization": 0.1}, {"render_mode": "rgb_array"}])
def test_the_sb3_vec_env_round_trips_exactly(clone, kw):
    venv = RollerRacerVecEnv(8, seed=3, max_episode_steps=50, **kw)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        venv.step(rng.uniform(-1, 1, (8, 1)).astype(np.float32))
    twin = clone(pickle.dumps(venv)) if clone is pickle.loads else clone(venv)
    assert twin.get_state() == venv.get_state()
    for _ in range(60):  # across episode ends and autoresets
        a = rng.uniform(-1, 1, (8, 1)).astype(np.float32)
        o1, r1, d1, i1 = venv.step(a)
        o2, r2, d2, i2 = twin.step(a)
        assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
        assert np.array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.keys() == y.keys()
            for k in x:
                assert np.array_equal(x[k], y[k]), k
    if kw.get("render_mode"):
        assert np.array_equal(venv.get_images()[0], twin.get_images()[0])


# --- 6. buffer shapes; restored states ---------------------------------------------------


def _factor_pairs(total: int) -> list[tuple[int, int]]:
    return [(a, total // a) for a in range(1, total + 1) if total % a == 0]


@pytest.mark.parametrize("n", [4, 6])
def test_buffers_of_the_right_length_but_the_wrong_shape_are_refused(n):
    core = _core.BatchCore(n, 0)
    od, idim = core.obs_dim, core.info_dim
    good = dict(
        obs=np.zeros((n, od), np.float32),
        reward=np.zeros(n),
        terminated=np.zeros(n, bool),
        truncated=np.zeros(n, bool),
        info=np.zeros((idim, n)),
    )
    a = np.zeros((n, 1), np.float32)
    tried = 0
    for shape in _factor_pairs(n * od):
        if shape == (n, od):
            continue
        bad = {**good, "obs": np.zeros(shape, np.float32)}
        state = core.get_state()
        with pytest.raises(ValueError, match="obs must have shape"):
            core.step(a, **bad)
        with pytest.raises(ValueError, match="obs must have shape"):
            core.reset(bad["obs"], good["info"])
        with pytest.raises(ValueError, match="obs must have shape"):
            core.observe(bad["obs"])
        assert core.get_state() == state
        tried += 1
        fin = np.zeros(shape, np.float32)
        with pytest.raises(ValueError, match="final_obs must have shape"):
            core.step(a, **good, final_obs=fin)
    for shape in _factor_pairs(n * idim):
        if shape == (idim, n):
            continue
        with pytest.raises(ValueError, match="info must have shape"):
            core.step(a, **{**good, "info": np.zeros(shape)})
        tried += 1
    for name in ("reward", "terminated", "truncated"):
        for shape in [(n, 1), (1, n)]:
            arr = np.zeros(shape, good[name].dtype)
            with pytest.raises(ValueError, match=name):
                core.step(a, **{**good, name: arr})
            tried += 1
    assert tried >= 8


def _fnv(data: bytes) -> int:
    """FNV-1a, 64 bit: the state's checksum, written independently of the kernel's."""
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) % 2**64
    return h


# the record's rows: p, phi, phid, psi, x, y, the axis (2), the carried sin/cos of phi and
# psi (4), the score's bound, x0, y0 and sum of psi, the hinge's offset, and the last
# observation's noise (6), the play's gap and the hinge's rate, and the goal (x, y and its
# distance at the reset; 0 without a goal)
HEADER, ROWS = 24, 28
RECORD = ROWS * 8 + 8 + 1 + 32 + 8 + 16 + 12 * 8
ROW = {"p": 0, "phi": 1, "phid": 2, "psi": 3, "x": 4, "y": 5, "bound": 12, "psi_sum": 15}
ROW["offset"], ROW["noise"], ROW["gap"], ROW["uh"] = 16, 17, 23, 24
ROW["goal_x"], ROW["goal_y"], ROW["goal_d0"] = 25, 26, 27
PARAMS_AT = ROWS * 8 + 8 + 1 + 32 + 8 + 16


def _tampered(state: bytes, env: int, offset: int, fmt: str, value) -> bytes:
    body = bytearray(state[:-8])
    struct.pack_into("<" + fmt, body, HEADER + env * RECORD + offset, value)
    return bytes(body) + struct.pack("<Q", _fnv(bytes(body)))


TAMPER = [
    (ROW["x"] * 8, "d", 1e300, "float32"),
    (ROW["y"] * 8, "d", -1e39, "float32"),
    (ROW["psi"] * 8, "d", 1e39, "float32"),
    (ROW["p"] * 8, "d", 1e300, "float32"),
    (ROW["phi"] * 8, "d", 0.81, "phi_max"),
    (ROW["phid"] * 8, "d", 10.5, "phid_max"),
    (ROW["x"] * 8, "d", nan, "not finite"),
    (ROW["bound"] * 8, "d", 1e300, "float32"),
    (ROW["bound"] * 8, "d", 0.5, "measures no bound"),
    (ROW["psi_sum"] * 8, "d", inf, "float32"),
    (ROW["offset"] * 8, "d", 0.01, "offset"),
    (ROW["offset"] * 8, "d", nan, "phi_offset"),
    (ROW["noise"] * 8, "d", 0.01, "noise"),
    ((ROW["noise"] + 5) * 8, "d", -1e-9, "noise"),
    (ROW["gap"] * 8, "d", 1e-6, "gap"),
    (ROW["uh"] * 8, "d", 10.5, "hinge's rate"),
    (ROW["uh"] * 8, "d", nan, "hinge's rate"),
    (ROW["goal_x"] * 8, "d", 3.0, "no goal"),
    (ROW["goal_d0"] * 8, "d", nan, "goal's distance"),
    (ROWS * 8, "Q", 1001, "max_episode_steps"),
    (ROWS * 8, "Q", 2**64 - 1, "max_episode_steps"),
    (ROWS * 8 + 8, "B", 2, "reset flag"),
    (PARAMS_AT, "d", BASE["m1"] * 1.2, "domain randomisation"),
    (PARAMS_AT + 8 * 2, "d", BASE["I1"] * 0.8, "domain randomisation"),
    (PARAMS_AT + 8 * 11, "d", -1.0, "k2"),
    (PARAMS_AT, "d", inf, "m1"),
]


@pytest.mark.parametrize("offset, fmt, value, match", TAMPER)
def test_a_state_with_a_recomputed_checksum_is_still_validated_field_by_field(
    offset, fmt, value, match
):
    env = RollerRacerVectorEnv(num_envs=3, max_episode_steps=1000, domain_randomization=0.1)
    env.reset(seed=1)
    env.step(np.full((3, 1), 0.5, np.float32))
    state = env.get_state()
    env.set_state(state)  # the untampered state is accepted
    bad = _tampered(state, 1, offset, fmt, value)
    with pytest.raises(ValueError, match=match):
        env.set_state(bad)
    assert env.get_state() == state


@pytest.mark.parametrize(
    "row, value, match",
    [
        ("goal_d0", 30.0, "not a goal"),  # beyond goal_max_distance
        ("goal_d0", 4.0, "not a goal"),  # short of goal_min_distance
        ("goal_x", 0.0, "not a goal"),  # no longer at its distance from the start
        ("goal_y", inf, "float32"),
    ],
)
def test_a_goal_state_with_a_goal_it_could_not_have_drawn_is_refused(row, value, match):
    from roller_racer import RollerRacerGoalVectorEnv

    env = RollerRacerGoalVectorEnv(num_envs=3)
    env.reset(seed=1)
    env.step(np.full((3, 1), 0.5, np.float32))
    state = env.get_state()
    env.set_state(state)
    gx, gy, d0 = struct.unpack_from("<3d", state, HEADER + RECORD + ROW["goal_x"] * 8)
    assert 5.0 <= d0 <= 20.0 and np.hypot(gx, gy) == pytest.approx(d0)  # the layout
    with pytest.raises(ValueError, match=match):
        env.set_state(_tampered(state, 1, ROW[row] * 8, "d", value))
    assert env.get_state() == state


@pytest.mark.parametrize("value, match", [(1.5, "outside"), (nan, "outside"), (-inf, "outside")])
def test_a_state_with_a_bad_action_on_its_way_to_the_drive_is_refused(value, match):
    """With action_delay = 3 each record ends with the 3 actions on their way to the drive,
    each within [-1, 1] (the drive clips what it takes)."""
    delay = 3
    env = RollerRacerVectorEnv(num_envs=2, action_delay=delay)
    env.reset(seed=4)
    for _ in range(5):
        env.step(np.full((2, 1), 0.7, np.float32))
    state = env.get_state()
    record = RECORD + 8 * delay
    assert len(state) == HEADER + 2 * record + 8
    queue_at = HEADER + record + RECORD  # env 1's first queued action
    assert struct.unpack_from("<d", state, queue_at)[0] == pytest.approx(0.7)
    body = bytearray(state[:-8])
    struct.pack_into("<d", body, queue_at + 8, value)
    bad = bytes(body) + struct.pack("<Q", _fnv(bytes(body)))
    with pytest.raises(ValueError, match=match):
        env.set_state(bad)
    assert env.get_state() == state


# --- 7. messages: every refusal names the argument ---------------------------------------

HOSTILE = [
    None,
    True,
    -1,
    0,
    2**31,
    2**32,
    2**63,
    2**64,
    2**200,
    -(2**70),
    -0.0,
    1e-300,
    1e300,
    -1e300,
    nan,
    inf,
    -inf,
    "x",
    "",
    b"x",
    [1.0],
    (1,),
    {},
    {"m1": 1.0},
    {"zz": 1.0},
    {"m1": "a"},
    {"m1": nan},
    np.float32(1),
    np.int64(-1),
    np.array([1.0]),
    object(),
]
CLASSES = {
    "env": lambda **kw: RollerRacerEnv(**kw),
    "vector": lambda **kw: RollerRacerVectorEnv(num_envs=2, **kw),
    "sb3": lambda **kw: RollerRacerVecEnv(2, **kw),
    "core": lambda **kw: _core.BatchCore(2, 0, **kw),
}
KEYWORDS = [*ENV_DEFAULTS, "render_mode", "num_envs", "max_episode_steps", "seed"]


def _names(e: BaseException, name: str, value) -> bool:
    msg = str(e)
    keys = list(value) if isinstance(value, dict) else []
    return name in msg or any(str(k) in msg for k in keys)


def _refusal_or_env(make, name: str, value):
    try:
        return make()
    except (ValueError, TypeError, IndexError) as e:
        assert _names(e, name, value), f"{name}={value!r}: {type(e).__name__}: {e}"
        return None


# every keyword of every class that has it: the core has no render mode, and the single env
# no num_envs, max_episode_steps or seed keyword
KEYWORD_CASES = [
    (where, name)
    for name in KEYWORDS
    for where in CLASSES
    if not (where == "core" and name == "render_mode")
    and not (where == "env" and name in ("num_envs", "max_episode_steps", "seed"))
]


@pytest.mark.parametrize(("where", "name"), KEYWORD_CASES)
def test_every_refusal_of_a_keyword_names_it(where, name):
    for value in HOSTILE:
        if where == "core" and name in ("num_envs", "seed"):
            make = (
                (lambda v=value: _core.BatchCore(v, 0))
                if name == "num_envs"
                else (lambda v=value: _core.BatchCore(2, v))
            )
        elif name == "num_envs":
            make = {
                "vector": lambda v=value: RollerRacerVectorEnv(num_envs=v),
                "sb3": lambda v=value: RollerRacerVecEnv(v),
            }[where]
        elif name == "seed" and where != "core":
            make = {
                "vector": lambda v=value: RollerRacerVectorEnv(num_envs=2).reset(seed=v),
                "sb3": lambda v=value: RollerRacerVecEnv(2, seed=v),
            }[where]
        else:
            make = lambda v=value: CLASSES[where](**{name: v})  # noqa: E731
        _refusal_or_env(make, name, value)


GOAL_CLASSES = {
    "goal": lambda **kw: RollerRacerGoalEnv(**kw),
    "goal_vector": lambda **kw: RollerRacerGoalVectorEnv(num_envs=2, **kw),
    # the core with a goal (the start frame it needs)
    "core": lambda **kw: _core.BatchCore(2, 0, **{"reward_axis": "start_heading", **kw}),
}
GOAL_CASES = [
    (where, name)
    for name in [*GOAL_ENV_DEFAULTS, "render_mode", "num_envs", "max_episode_steps"]
    for where in GOAL_CLASSES
    if not (where == "goal" and name in ("num_envs", "max_episode_steps"))
    and not (where == "core" and name not in GOAL_DEFAULTS)
]


@pytest.mark.parametrize(("where", "name"), GOAL_CASES)
def test_every_refusal_of_a_goal_envs_keyword_names_it(where, name):
    for value in HOSTILE:
        if name == "num_envs":
            make = lambda v=value: RollerRacerGoalVectorEnv(num_envs=v)  # noqa: E731
        elif where == "core" and name != "goal_reward":
            make = lambda v=value: GOAL_CLASSES["core"](goal_reward="dense", **{name: v})  # noqa: E731
        else:
            make = lambda v=value: GOAL_CLASSES[where](**{name: v})  # noqa: E731
        _refusal_or_env(make, name, value)


@pytest.mark.parametrize("value", HOSTILE, ids=[repr(v)[:20] for v in HOSTILE])
def test_every_refusal_of_a_method_argument_names_it(value):
    env, venv, core = RollerRacerEnv(), RollerRacerVectorEnv(num_envs=3), _core.BatchCore(3, 0)
    # 8 envs: any count of 2**31 or more exceeds the bench's budget of 1e10 env steps
    big = _core.BatchCore(8, 0)
    trace = np.zeros((2, 2))
    for name, call in [
        ("seed", lambda: env.reset(seed=value)),
        ("seed", lambda: venv.reset(seed=value)),
        ("index", lambda: venv.state_dict(value)),
        ("index", lambda: venv.env_params(value)),
        ("state", lambda: env.set_state(value)),
        ("action", lambda: env.step(value)),
        ("actions", lambda: venv.step(value)),
        ("index", lambda: core.env_state(value)),
        ("index", lambda: core.seed_env(value, 0)),
        ("seed", lambda: core.seed_env(0, value)),
        ("seed", lambda: core.seed(value)),
        ("steps", lambda: big.bench(value)),
        ("threads", lambda: big.bench(1, value)),
        ("width", lambda: core.render(0, trace, 0.0, 0.0, 1.0, value, 10)),
        ("height", lambda: core.render(0, trace, 0.0, 0.0, 1.0, 10, value)),
        ("index", lambda: core.render(value, trace, 0.0, 0.0, 1.0, 10, 10)),
        ("N", lambda: _core.alpha_max(value, 1.0)),
        ("N", lambda: _core.periodic_regime(0.5, value)),
        ("n_max", lambda: _core.optimize_family(n_max=value, period=1.0)),
        ("intervals", lambda: _core.stroke_gait(0.5, 5.0, 100.0, value)),
        ("alpha", lambda: analysis.periodic_speed(value, 2)),
        ("N", lambda: analysis.periodic_speed(0.5, value)),
        ("T", lambda: analysis.periodic_speed(0.5, 2, value)),
        ("ctrl_cost_weight", lambda: analysis.optimal_stroke(ctrl_cost_weight=value)),
    ]:
        if name in ("threads",) and value in (0,):
            continue  # threads = 0: all cores, a valid value
        _refusal_or_env(call, name, value)


def test_a_bad_trace_buffer_is_named():
    core = _core.BatchCore(1, 0)
    with pytest.raises(ValueError, match="trace must be a C-contiguous"):
        core.render(0, np.zeros((4, 2))[::2], 0.0, 0.0, 1.0, 10, 10)
    with pytest.raises(ValueError, match="trace must have shape"):
        core.render(0, np.zeros((4, 3)), 0.0, 0.0, 1.0, 10, 10)


# --- 8. the command line: a user error is one line on stderr, exit status 2 --------------

AGENT = Path(__file__).resolve().parents[1] / "training" / "agents" / "ppo" / "RollerRacer-v0_1"
ADAPTIVE = Path(__file__).resolve().parents[1] / "training" / "agents" / "robust10_adaptive"
CLI_ERRORS = [
    ["demo", "--seconds", "-5"],
    ["demo", "--seconds", "nan"],
    ["demo", "--N", "0"],
    ["demo", "--T", "inf"],
    ["bench", "--seconds", "nan"],
    ["bench", "--seconds", "-1"],
    ["bench", "--seconds", "0"],
    ["soak", "--num-envs", "0"],
    ["soak", "--steps", "-1"],
    ["optimum", "--mesh", "0"],
    ["optimum", "--phi-max", "-1"],
    ["optimum", "--ctrl-cost-weight", "nan"],
    ["compare", "/nonexistent/run"],
    ["compare", "."],
    ["reproduce", "--points", "0"],
    ["reproduce", "--period", "-1"],
    ["train", "--algo", "nosuch"],
    ["train", "--config", "/nonexistent.yaml"],
    ["train", "--set", "hyperparams.learning_rate=abc"],
    ["train", "--set", "=5"],
    ["train", "--set", "noequals"],
    ["train", "--set", "env.dt=-1"],
    ["train", "--set", "env.substeps=99999"],
    ["train", "--set", "hyperparams.nosuch=1"],
    ["train", "--set", "eval.select=x"],
    ["train", "--set", "eval.select=robustness.p10"],  # without eval.robustness
    [
        "train",
        "--set",
        "eval.select=robustness.x,eval.robustness.spread=0.1,eval.robustness.vehicles=2",
    ],
    ["train", "--set", "eval.robustness.spread=2,eval.robustness.vehicles=4"],
    ["train", "--set", "eval.robustness.spread=0.1,eval.robustness.vehicles=0"],
    ["train", "--set", "eval.robustness.spread=0.1"],  # no vehicles
    ["train", "--set", "reward_per_bound.floor=-1"],
    ["train", "--set", "reward_per_bound.floor=x"],
    ["train", "--set", "reward_per_bound.nosuch=1"],
    ["train", "--set", "reward_per_bound=3"],
    ["train", "--set", "eval.select=task.median"],  # without eval.task
    ["train", "--set", "eval.task.episodes=2"],  # RollerRacer-v0 has no score
    [
        "train",
        "--set",
        "env_id=RollerRacerPrototype-v0,eval.task.episodes=0",
    ],
    [
        "train",
        "--set",
        "env_id=RollerRacerPrototype-v0,eval.task.episodes=2,eval.task.nosuch=1",
    ],
    [
        "train",
        "--set",
        "env_id=RollerRacerPrototype-v0,eval.task.episodes=2,eval.task.seed=-1",
    ],
    ["train", "--set", "frame_stack=0"],
    ["train", "--set", "frame_stack=x"],
    ["train", "--set", "frame_stack=true"],
    ["train", "--config", "/dev/null"],  # not a mapping
    # a policy: MlpPolicy or module.Class, a class of SB3's that fits the algorithm
    ["train", "--set", "policy=nosuch.Policy"],
    ["train", "--set", "policy=roller_racer.policies.NoSuchPolicy"],
    ["train", "--set", "policy=roller_racer.policies.MIRROR_SIGN"],  # not a class
    ["train", "--set", "policy=3"],
    ["train", "--set", "policy=.MirrorActorCriticPolicy"],
    ["train", "--set", "policy=stable_baselines3.sac.policies.SACPolicy"],  # off-policy
    [
        "train",
        "--algo",
        "sac",
        "--set",
        "policy=roller_racer.policies.MirrorActorCriticPolicy,normalize.norm_obs=false",
    ],
    # schedules: rl-zoo3's lin_<initial>, nothing else
    ["train", "--set", "hyperparams.learning_rate=lin_x"],
    ["train", "--set", "hyperparams.learning_rate=cos_1e-3"],
    ["train", "--set", "hyperparams.learning_rate=lin_-1e-3"],
    ["train", "--set", "hyperparams.clip_range=lin_nan"],
    ["train", "--set", "hyperparams.learning_rate=[1]"],
    ["train", "--torch-threads", "0"],
    ["train", "--total-timesteps", "0"],
    ["train", "--num-envs", "-1"],
    ["train", "--seed", "x"],
    ["train", "--phase-clock", "-1"],
    # the adaptive stroke's training: bad numbers; its agent cannot be exported
    ["adaptive", "out", "--spread", "1.5"],
    ["adaptive", "out", "--vehicles", "3"],
    ["adaptive", "out", "--holdout", "0.9"],
    ["adaptive", "out", "--epochs", "0"],
    ["compare", str(ADAPTIVE), "--export", "out"],
    # a real agent: the thread count is what is wrong
    ["compare", str(AGENT), "--torch-threads", "0"],
    ["compare", str(AGENT), "--task-episodes", "-1"],
    ["robustness", str(AGENT), "--replicas", "-1"],
    ["robustness", str(AGENT), "--noise", "nan"],
    ["robustness", str(AGENT), "--noise", "-1"],
    ["robustness", str(AGENT), "--torch-threads", "-2"],
]


def _run_cli(args: list[str]) -> tuple[int, str]:
    """``roller-racer <args>`` in this process: (exit status, stderr)."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = cli_main(args)
        except SystemExit as e:  # argparse's usage errors
            status = e.code if isinstance(e.code, int) else 1
    return status, err.getvalue()


def test_user_errors_are_one_line_on_stderr_with_exit_status_2(tmp_path, monkeypatch):
    """Each is found before any work starts: no run folder is made, nothing trains."""
    monkeypatch.chdir(tmp_path)
    for args in CLI_ERRORS:
        status, stderr = _run_cli(args)
        lines = stderr.strip().splitlines()
        assert status == 2, (args, status, stderr[-1500:])
        assert len(lines) == 1 and "Traceback" not in stderr, (args, stderr[-1500:])
        assert lines[0].startswith("roller-racer") and "error" in lines[0], (args, lines)
        assert not (tmp_path / "runs").exists(), args


def test_the_console_script_reports_a_user_error_in_one_line(tmp_path):
    r = subprocess.run(
        [str(EXE), "compare", "no-such-run"], cwd=tmp_path, capture_output=True, text=True
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert "no-such-run" in r.stderr


# === second round (issue #33) =============================================================
# Each class is fixed at its root (one reader per kind of file, one check of every output
# path, one place where a library's refusal becomes the command's error, one checker of
# numbers, the kernel's stability bound, one check of reset options, the env's lock on every
# public method, one formatter of numbers in the kernel's messages); the cases try each root
# from several sides.

TRAINED = Path(__file__).resolve().parents[1] / "training" / "agents" / "a2c" / "RollerRacer-v0_1"


def _one_line_error(args: list[str], *names: str) -> str:
    status, stderr = _run_cli(args)
    lines = stderr.strip().splitlines()
    assert status == 2, (args, status, stderr[-1500:])
    assert len(lines) == 1 and "Traceback" not in stderr, (args, stderr[-1500:])
    assert lines[0].startswith("roller-racer") and "error" in lines[0], (args, lines)
    for n in names:
        assert n in lines[0], (args, n, lines[0])
    return lines[0]


# --- 9. corrupt or foreign files: a one-line error naming the file ------------------------

BAD_CONFIGS = {
    "env_list.yaml": "algo: ppo\ntotal_timesteps: 64\nnum_envs: 2\nenv: [1, 2]\n",
    "hyper_int.yaml": "algo: ppo\ntotal_timesteps: 64\nnum_envs: 2\nhyperparams: 3\n",
    "eval_list.yaml": "algo: ppo\ntotal_timesteps: 64\nnum_envs: 2\neval: [1]\n",
    "normalize_bool.yaml": "algo: ppo\ntotal_timesteps: 64\nnum_envs: 2\nnormalize: yes\n",
    "steps_text.yaml": "algo: ppo\ntotal_timesteps: many\nnum_envs: 2\n",
    "envs_float.yaml": "algo: ppo\ntotal_timesteps: 64\nnum_envs: 2.5\n",
    "algo_list.yaml": "algo: [ppo]\ntotal_timesteps: 64\nnum_envs: 2\n",
    "no_steps.yaml": "algo: ppo\nnum_envs: 2\n",
    "a_list.yaml": "- 1\n- 2\n",
    "binary.yaml": "\x00\x01 not yaml",
    "unclosed.yaml": "algo: [ppo\n",
    "python_tag.yaml": "algo: !!python/object/apply:os.getcwd []\n",
}


@pytest.mark.parametrize("name", sorted(BAD_CONFIGS))
@pytest.mark.parametrize("command", ["train", "zoo-config"])
def test_a_bad_config_file_is_named_in_one_line(tmp_path, monkeypatch, name, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(BAD_CONFIGS[name])
    _one_line_error([command, "--config", name], name)
    assert not (tmp_path / "runs").exists()


def _copy_agent(tmp_path: Path, src: Path = TRAINED) -> Path:
    import shutil

    dest = tmp_path / "agent"
    shutil.copytree(src, dest)
    return dest


def _pickle_of_another_env(path: Path) -> None:
    """VecNormalize statistics of an env with a phase clock (8 observations, not 6)."""
    from stable_baselines3.common.vec_env import VecNormalize

    VecNormalize(RollerRacerVecEnv(1, phase_clock=1.0)).save(str(path))


AGENT_DAMAGE = {
    "truncated model": lambda a: (a / "RollerRacer-v0.zip").write_bytes(
        (a / "RollerRacer-v0.zip").read_bytes()[:1000]
    ),
    "a zip that is no model": lambda a: (
        __import__("zipfile").ZipFile(a / "RollerRacer-v0.zip", "w").close()
    ),
    "statistics not a pickle": lambda a: (a / "RollerRacer-v0" / "vecnormalize.pkl").write_text(
        "not a pickle"
    ),
    "statistics a pickle of something else": lambda a: (
        a / "RollerRacer-v0" / "vecnormalize.pkl"
    ).write_bytes(pickle.dumps({"obs_rms": 1})),
    "statistics of another env": lambda a: _pickle_of_another_env(
        a / "RollerRacer-v0" / "vecnormalize.pkl"
    ),
    "config not yaml": lambda a: (a / "config.yaml").write_text("algo: [a2c\n"),
    "config of an unknown algorithm": lambda a: (a / "config.yaml").write_text("algo: nosuch\n"),
    "config env a list": lambda a: (a / "config.yaml").write_text("algo: a2c\nenv: [1]\n"),
}
DAMAGED_FILE = {
    "truncated model": "RollerRacer-v0.zip",
    "a zip that is no model": "RollerRacer-v0.zip",
    "statistics not a pickle": "vecnormalize.pkl",
    "statistics a pickle of something else": "vecnormalize.pkl",
    "statistics of another env": "vecnormalize.pkl",
    "config not yaml": "config.yaml",
    "config of an unknown algorithm": "config.yaml",
    "config env a list": "config.yaml",
}


@pytest.mark.parametrize("damage", sorted(AGENT_DAMAGE))
@pytest.mark.parametrize("command", ["compare", "robustness"])
def test_a_damaged_agent_is_a_one_line_error_naming_its_file(tmp_path, damage, command):
    agent = _copy_agent(tmp_path)
    AGENT_DAMAGE[damage](agent)
    _one_line_error([command, str(agent), "--out", str(tmp_path / "out")], DAMAGED_FILE[damage])


IDENTIFIER_DAMAGE = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:500]),
    "empty": lambda p: p.write_bytes(b""),
    "text": lambda p: p.write_text("weights"),
    "no layers": lambda p: np.savez(p, x_mean=np.zeros(300), x_std=np.ones(300)),
    "wrong shapes": lambda p: np.savez(
        p,
        w0=np.zeros((3, 2)),
        b0=np.zeros(2),
        x_mean=np.zeros(300),
        x_std=np.ones(300),
        y_mean=np.zeros(2),
        y_std=np.ones(2),
    ),  # fmt: skip
}


@pytest.mark.parametrize("damage", sorted(IDENTIFIER_DAMAGE))
def test_a_damaged_identifier_is_a_one_line_error_naming_it(tmp_path, damage):
    agent = _copy_agent(tmp_path, ADAPTIVE)
    path = agent / "identifier.npz"
    IDENTIFIER_DAMAGE[damage](path)
    if not path.exists():  # np.savez appends .npz to a name without it; this one has it
        raise AssertionError(path)
    _one_line_error(["robustness", str(agent), "--out", str(tmp_path / "out")], "identifier.npz")


def test_a_zoo_file_cannot_run_code_through_yaml_tags(tmp_path):
    """rl-zoo3's config.yml and args.yml are read with the safe loader plus the two python
    tags the zoo writes (an OrderedDict, a tuple): a tag that would call a function is an
    error naming the file, and the function is not called."""
    import collections

    from roller_racer.lab import agents

    stats = tmp_path / "RollerRacer-v0"
    stats.mkdir()
    marker = tmp_path / "ran"
    (stats / "args.yml").write_text(
        "!!python/object/apply:pathlib.Path.touch "
        f"[!!python/object/apply:pathlib.Path [{marker}]]\n"
    )
    with pytest.raises(agents.UserError, match="args.yml"):
        agents.config_from_zoo(stats)
    assert not marker.exists()
    zoo_args = collections.OrderedDict(
        [
            ("algo", "ppo"),
            ("env_kwargs", collections.OrderedDict(action_mode="velocity")),
            ("pair", (1, 2)),
        ]
    )
    import yaml

    (stats / "args.yml").write_text(yaml.dump(zoo_args))  # the python tags the zoo writes
    cfg = agents.config_from_zoo(stats)
    assert cfg["algo"] == "ppo" and cfg["env"] == {"action_mode": "velocity"}


# --- 10. outputs that cannot be written fail before the work, in one line -----------------


def _outputs(b: str) -> list[tuple[str, list[str]]]:
    """Every output path of every command (the flag, the command), each under a regular
    file ``b``, so that nothing, root included, can make the folder."""
    return [
        ("--runs-dir", ["train", "--runs-dir", f"{b}/runs", "--total-timesteps", "64"]),
        ("--out", ["compare", str(TRAINED), "--out", f"{b}/out"]),
        ("--export", ["compare", str(TRAINED), "--export", f"{b}/agent"]),
        ("--out", ["robustness", str(TRAINED), "--out", f"{b}/out", "--vehicles", "2"]),
        ("--json", ["bench", "--json", f"{b}/bench.json", "--seconds", "0.01"]),
        ("--out", ["zoo-config", "--algo", "ppo", "--out", f"{b}/ppo.yml"]),
        ("--results", ["benchmark", "--algos", "ppo", "--seeds", "0", "--results", f"{b}/r"]),
        ("--runs-dir", ["benchmark", "--algos", "ppo", "--seeds", "0", "--runs-dir", f"{b}/r"]),
        ("--report", ["benchmark", "--report-only", "--report", f"{b}/benchmark.md"]),
        ("--out", ["reproduce", "--out", f"{b}/out"]),
        ("out", ["adaptive", f"{b}/agent", "--vehicles", "10"]),
    ]


def test_every_output_path_is_checked_before_the_work_starts(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for flag, args in _outputs(str(blocked)):
        _one_line_error(args, f"{flag} {blocked}/", "cannot write there")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file"]  # nothing was written


def test_the_tune_commands_outputs_are_checked_before_the_study_opens(tmp_path):
    need("optuna")
    blocked = tmp_path / "a-file"
    blocked.write_text("")
    for args in (
        ["tune", "--runs-dir", f"{blocked}/runs", "--n-trials", "0"],
        ["tune", "--storage", f"sqlite:///{blocked}/t.db", "--n-trials", "0"],
        ["tune", "--export-config", f"{blocked}/best.yaml", "--n-trials", "0"],
    ):
        _one_line_error(args, "cannot write there")


# --- 10b. the cluster flags: a one-line error before any run, not Ray's minutes of waiting ---

CLUSTER_REFUSALS = [
    (["benchmark", "--algos", "ppo", "--seeds", "0", "--ray-address", "nohost"], "HOST:PORT"),
    (["benchmark", "--algos", "ppo", "--seeds", "0", "--ray-address", "h:x"], "HOST:PORT"),
    # nothing listens on port 1: "no Ray head answers" (or, without Ray, "needs Ray")
    (["benchmark", "--algos", "ppo", "--seeds", "0", "--ray-address", "127.0.0.1:1"], "Ray"),
    (["tune", "--n-trials", "1", "--ray-address", "127.0.0.1:1"], "--storage postgresql"),
    (
        ["tune", "--ray-address", "127.0.0.1:1", "--workers", "0"]
        + ["--storage", "postgresql://x@127.0.0.1:1/db"],
        "--workers",
    ),
]


@pytest.mark.parametrize(
    ("args", "name"), CLUSTER_REFUSALS, ids=[" ".join(a)[:60] for a, _ in CLUSTER_REFUSALS]
)
def test_a_bad_cluster_argument_is_a_one_line_error(tmp_path, monkeypatch, args, name):
    if args[0] == "tune":
        need("optuna")
    monkeypatch.chdir(tmp_path)
    _one_line_error(args, name)
    assert list(tmp_path.iterdir()) == []  # nothing was written


# --- 11. a library's refusal of an argument is the command's one-line error --------------

LIBRARY_REFUSALS = [
    (["optimum", "--phi-max", "4", "--no-collocation"], "phi_max"),
    (["optimum", "--phi-max", "2.5", "--no-collocation"], "phi_max"),
    (["optimum", "--phi-max", "3.1", "--no-collocation"], "phi_max"),
    (["demo", "--alpha", "5"], "alpha"),
    (["demo", "--alpha", "-0.5"], "alpha"),
    (["train", "--set", "env.dt=1000.0", "--total-timesteps", "64"], "dt"),
]


@pytest.mark.parametrize(("args", "name"), LIBRARY_REFUSALS, ids=lambda a: " ".join(a)[:40])
def test_a_library_refusal_reaches_the_user_as_one_line(tmp_path, monkeypatch, args, name):
    monkeypatch.chdir(tmp_path)
    _one_line_error(args, name)


# --- 12. every public constructor and setter checks its numbers ---------------------------


# (the argument, a call that passes it, whether it has an upper bound: the drive's limits,
# or 1 for a gain; a period or step of 1e300 s is absurd but well defined)
CONSTRUCTORS = [
    ("alpha", lambda v: NSharpGait(v, 2), True),
    ("alpha", lambda v: SinusoidGait(v), True),
    ("T", lambda v: NSharpGait(0.5, 2, v), False),
    ("phi0", lambda v: NSharpGait(0.5, 2, phi0=v), True),
    ("dt", lambda v: NSharpGait(0.5, 2, dt=v), False),
    ("period", lambda v: TabulatedGait(np.sin, v), False),
    ("amplitude", lambda v: StrokeGait(v, 10.0, 120.0), True),
    ("rate", lambda v: StrokeGait(0.8, v, 120.0), True),
    ("accel", lambda v: StrokeGait(0.8, 10.0, v), True),
    ("gain", lambda v: StrokeGait(0.8, 10.0, 120.0, gain=v), True),
    (
        "amplitude",
        lambda v: StrokeGait(0.8, 10.0, 120.0).set_strokes(np.array([0.5, v]), 10.0),
        True,
    ),
    ("threshold", lambda v: BangBangFeedback(v), True),
]
BAD_NUMBERS = [nan, inf, -inf, -1.0, "0.5", True]


@pytest.mark.parametrize(
    ("name", "make", "bounded"),
    CONSTRUCTORS,
    ids=[f"{c[0]}-{i}" for i, c in enumerate(CONSTRUCTORS)],
)
def test_every_gait_refuses_a_bad_number_naming_it(name, make, bounded):
    values = BAD_NUMBERS + [1e300] * bounded + [None] * (name != "gain")  # gain=None: the default
    for v in values:
        with pytest.raises(ValueError, match=name) as e:
            make(v)
        assert len(str(e.value)) < 200, str(e.value)


def test_gaits_beyond_the_drives_limits_are_refused():
    with pytest.raises(ValueError, match=r"alpha .*phi_max - \|phi0\|"):
        NSharpGait(0.5, 2, phi0=0.4)  # swings to 0.9 > 0.8
    with pytest.raises(ValueError, match="amplitude .*phi_max"):
        StrokeGait(0.9, 10.0, 120.0)
    with pytest.raises(ValueError, match="rate .*phid_max"):
        StrokeGait(0.8, 11.0, 120.0)
    with pytest.raises(ValueError, match="threshold .*phi_max"):
        BangBangFeedback(0.81)
    with pytest.raises(ValueError, match="one shape"):
        StrokeGait(np.array([0.5, 0.6]), np.array([8.0, 9.0, 10.0]), 120.0)
    with pytest.raises(ValueError, match="phi must be a function"):
        TabulatedGait(3.0, 1.0)  # type: ignore[arg-type]
    # the limits are the gait's own: a wider joint admits the wider swing
    assert NSharpGait(0.5, 2, phi0=0.4, limits={"phi_max": 1.0}).alpha == 0.5


def test_the_wrappers_refuse_bad_numbers():
    from roller_racer.lab.robustness import ObservationNoise
    from roller_racer.sb3 import BoundRewardScale

    gait = NSharpGait(0.5, 2)
    for v in (nan, inf, -1e-6):
        with pytest.raises(ValueError, match="noise"):
            ObservationNoise(gait, v, 0)
    for v in (-1, 1.5, "0"):
        with pytest.raises(ValueError, match="seed"):
            ObservationNoise(gait, 1e-6, v)
    for v in (0.0, -1.0, nan, inf):
        with pytest.raises(ValueError, match="floor"):
            BoundRewardScale(RollerRacerVecEnv(1), floor=v)
    assert analysis is not None


def test_the_zoos_evaluation_callback_checks_its_numbers():
    """rl-zoo3 builds SteadySpeedEval from its hyper-parameter file's callback entry."""
    from roller_racer.lab.train import SteadySpeedEval

    for kw, name in (
        ({"every": 0}, "every"),
        ({"every": 2.5}, "every"),
        ({"seconds": nan}, "seconds"),
        ({"seconds": -1.0}, "seconds"),
        ({"tail": 0.0}, "tail"),
        ({"seconds": 10.0, "tail": 20.0}, "tail"),
        ({"seed": -1}, "seed"),
    ):
        with pytest.raises(ValueError, match=name):
            SteadySpeedEval(**kw)


def test_stroke_speed_names_the_amplitude_and_the_rate():
    with pytest.raises(ValueError, match="amplitude") as e:
        analysis.stroke_speed(5, 10)
    assert "alpha" not in str(e.value)
    with pytest.raises(ValueError, match="rate"):
        analysis.stroke_speed(0.5, 11)


# --- 13. a step beyond RK4's stability is refused at construction (docs/dynamics.md §12) --


def _h_max_oracle(p: dict, phid_max: float = 10.0, phi_max: float = 0.8) -> float:
    """The largest stable RK4 step by the NumPy oracle's own coefficients: RK4's real
    stability bound (the root of |R(z)| = 1, found here by bisection) over the fastest decay
    rate of the momentum equation, C + phid_max |A / phid|, on a fine grid of the joint
    range."""
    from numpy_oracle import Oracle

    def R(z: float) -> float:
        return 1 + z + z * z / 2 + z**3 / 6 + z**4 / 24

    lo, hi = -3.0, -2.0  # |R| > 1 at -3, < 1 at -2
    for _ in range(200):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if abs(R(mid)) > 1 else (lo, mid)
    A, _, _, C, *_ = Oracle(p).terms(np.linspace(-phi_max, phi_max, 20001))
    return -hi / np.max(C + phid_max * np.abs(A))


@pytest.mark.parametrize(
    "scale",
    [
        {"m1": 2e-5, "m2": 2e-5, "I1": 2e-5, "I2": 2e-5},  # light: C grows as 1 / mass
        {"k1": 1e5, "k2": 1e5},  # stiff friction
        {"k2": 1e5},
        {"m1": 1e-4, "m2": 1e-4, "I1": 1e-4, "I2": 1e-4, "k1": 10.0},
    ],
    ids=["light", "stiff", "stiff-rear", "light-stiff"],
)
def test_the_largest_stable_step_is_the_oracles_and_holds_on_both_sides(scale):
    """The refusal's largest stable step against the oracle's; a step 2% inside it runs
    20 s of a full-rate bang-bang gait with every output finite and no numerical failure,
    and one 2% beyond it is refused, naming dt, substeps and that step."""
    from numpy_oracle import TABLE_II

    p = {k: v * scale.get(k, 1.0) for k, v in TABLE_II.items()}
    h = _h_max_oracle(p)
    with pytest.raises(ValueError, match=r"invalid dt = .*substeps = 4.*largest stable step") as e:
        RollerRacerVectorEnv(num_envs=2, params=p, dt=4 * h * 1.02)
    got = float(re.search(r"largest stable step ([0-9.e+-]+) s", str(e.value)).group(1))
    assert got == pytest.approx(h, rel=1e-4)  # the kernel's grid of 513 angles
    env = RollerRacerVectorEnv(num_envs=2, params=p, dt=4 * h * 0.98, max_episode_steps=None)
    env.reset(seed=0)
    for k in range(int(20 / env.dt)):
        a = np.full((2, 1), 1.0 if (k * env.dt) % 0.5 < 0.25 else -1.0, np.float32)
        obs, r, term, _, info = env.step(a)
        assert not term.any() and np.isfinite(obs).all() and np.isfinite(r).all(), k
    # friction dominates these vehicles: the speed stays of the order the gait can give
    assert np.abs(obs[:, 2]).max() < 100.0, obs


def test_the_reported_blow_ups_are_refused_naming_the_step():
    for kw in (
        {"dt": 1000.0},
        {"dt": 5.0, "substeps": 1},
        {"params": {k: BASE[k] * 1e-5 for k in ("m1", "m2", "I1", "I2")}},
    ):
        for make in (RollerRacerEnv, RollerRacerVectorEnv, lambda **k: RollerRacerVecEnv(1, **k)):
            with pytest.raises(ValueError, match=r"invalid dt .*raise substeps to >= \d+"):
                make(**kw)


def test_a_randomised_vehicle_beyond_the_step_is_drawn_again():
    """Masses drawn within +-99%: a vehicle drawn near the light end has a smaller stable
    step than the configured one (6e-5 s here); it is drawn again, so every drawn vehicle's
    own bound holds it."""
    dt = 4 * 1.2e-4
    env = RollerRacerVectorEnv(
        num_envs=64,
        dt=dt,
        domain_randomization={k: 0.99 for k in ("m1", "m2", "I1", "I2")},
        params={k: BASE[k] * 1e-3 for k in ("m1", "m2", "I1", "I2")},
    )
    env.reset(seed=1)
    limits = {"phi_max": 0.8, "phid_max": 10.0}
    for i in range(64):
        assert _h_max_oracle(env.env_params(i), **limits) >= dt / 4 * (1 - 1e-4), i


# --- 14. reset options: unknown keys are refused, in all three env classes -----------------


@pytest.mark.parametrize(
    ("options", "where"),
    [
        ({"seed": 3}, "env"),
        ({"reset_mak": np.ones(2, bool)}, "vector"),
        ({"seed": 3}, "vector"),
        ({"noise": 0.1}, "env"),
        ({"x": 1, "y": 2}, "vector"),
        (["reset_mask"], "vector"),
        ("seed=3", "env"),
    ],
)
def test_an_unknown_reset_option_is_refused_naming_it_and_leaves_the_env(options, where):
    env = RollerRacerEnv() if where == "env" else RollerRacerVectorEnv(num_envs=2)
    env.reset(seed=5)
    before = env.get_state()
    with pytest.raises(ValueError, match="option") as e:
        env.reset(seed=9, options=options)
    if isinstance(options, dict):
        assert all(str(k) in str(e.value) for k in options), str(e.value)
        accepted = "'reset_mask'" if where == "vector" else "none"
        assert f"accepts {accepted}" in str(e.value)
    if isinstance(options, dict) and "seed" in options:
        assert "reset(seed=...)" in str(e.value)
    assert env.get_state() == before


def test_the_vector_envs_reset_mask_still_works_and_a_bad_one_changes_nothing():
    env = RollerRacerVectorEnv(num_envs=3)
    env.reset(seed=1)
    before = env.get_state()
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(seed=2, options={"reset_mask": np.ones(2, bool)})
    assert env.get_state() == before  # the seed was not applied either
    obs, _ = env.reset(options={"reset_mask": np.array([True, False, False])})
    assert obs.shape == (3, 6)


def test_sb3_set_options_reaches_the_next_reset():
    """This env takes no reset options: set_options refuses a key at once (the options set
    before stay), and options put into SB3's own attribute behind its back are refused by
    the next reset, which then changes nothing."""
    venv = RollerRacerVecEnv(2, seed=0)
    venv.reset()
    before = venv.get_state()
    for options in ({"seed": 3}, [{}, {"bad": 1}]):
        with pytest.raises(ValueError, match="unknown reset option"):
            venv.set_options(options)
    assert venv._options == [{}, {}]
    venv.set_options({})  # nothing to pass: accepted
    venv._options = [{"seed": 3}, {}]
    with pytest.raises(ValueError, match=r"\['seed'\]"):
        venv.reset()
    assert venv.get_state() == before


# --- 15. threads: every public method runs under the env's lock ---------------------------


@pytest.mark.parametrize("where", ["env", "vector", "sb3"])
def test_reading_an_env_while_another_thread_steps_it(where):
    n = 1 if where == "env" else 4096
    env = {
        "env": lambda: RollerRacerEnv(),
        "vector": lambda: RollerRacerVectorEnv(num_envs=n, max_episode_steps=None),
        "sb3": lambda: RollerRacerVecEnv(n, max_episode_steps=None),
    }[where]()
    if where == "sb3":
        env.reset()
        step = lambda: env.step(np.full((n, 1), 0.5, np.float32))  # noqa: E731
        reads = [env.get_state, lambda: env.env_params(0), lambda: env.get_attr("dt"),
                 lambda: pickle.dumps(env)]  # fmt: skip
    else:
        env.reset(seed=0)
        a = np.full((n, 1) if where == "vector" else (1,), 0.5, np.float32)
        step = lambda: env.step(a)  # noqa: E731
        reads = [env.get_state, lambda: pickle.dumps(env)]
        reads += (
            [lambda: env.state_dict(0), lambda: env.env_params(0)] if n > 1 else [env.state_dict]
        )
    errors: list[BaseException] = []
    done, reads_over = threading.Event(), threading.Event()

    def stepper() -> None:
        # at least 300 steps, and on until the reader has made its rounds, so that every
        # read is made while this thread steps (on a loaded machine 300 steps could end
        # before the reader's first round began)
        try:
            k = 0
            while k < 300 or not reads_over.is_set():
                step()
                k += 1
        except BaseException as e:  # noqa: BLE001
            errors.append(e)
        finally:
            done.set()

    t = threading.Thread(target=stepper)
    t.start()
    rounds = 0
    while rounds < 20 and not done.is_set():  # done early only if the stepper failed
        for r in reads:
            try:
                r()
            except BaseException as e:  # noqa: BLE001
                errors.append(e)
        rounds += 1
    reads_over.set()
    t.join()
    assert not errors, errors[:3]
    assert rounds == 20


# --- 16. messages ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"heading_tau": -1e200}, "heading_tau"),
        ({"dt": 1e300}, "dt"),
        ({"ctrl_cost_weight": -1e300}, "ctrl_cost_weight"),
        ({"reset_noise_scale": -1e-300}, "reset_noise_scale"),
        ({"params": {"m1": -1e250}}, "m1"),
        ({"limits": {"phid_max": -1e308}}, "phid_max"),
        ({"phase_clock": -1e300}, "phase_clock"),
    ],
)
def test_a_refusal_shows_its_number_briefly(kw, name):
    with pytest.raises(ValueError, match=name) as e:
        RollerRacerEnv(**kw)
    assert len(str(e.value)) < 400 and "0000000000" not in str(e.value), str(e.value)


def test_an_action_buffer_that_aliases_an_output_says_so():
    core = _core.BatchCore(4, 0)
    obs = np.zeros((4, core.obs_dim), np.float32)
    info = np.zeros((core.info_dim, 4))
    rew, term, trunc = np.zeros(4), np.zeros(4, bool), np.zeros(4, bool)
    core.reset(obs, info)
    with pytest.raises(ValueError, match="actions share memory with an output buffer"):
        core.step(obs[:, :1], obs, rew, term, trunc, info)
    with pytest.raises(ValueError, match="truncated shares memory with another array"):
        core.step(np.zeros((4, 1), np.float32), obs, rew, term, term, info)
    with pytest.raises(ValueError, match="final_obs shares memory"):
        core.step(np.zeros((4, 1), np.float32), obs, rew, term, trunc, info, obs)
    # and a wrong dtype is still reported as one
    with pytest.raises(ValueError, match="got an array of dtype int64"):
        core.step(np.zeros((4, 1), np.int64), obs, rew, term, trunc, info)


def test_loading_the_committed_n_step_agents_through_the_zoo_warns_of_nothing():
    """rl-zoo3's enjoy loads with SB3's own ``load``: ``roller_racer.lab.zoo`` (its
    --gym-packages module) keeps SB3's warning about the saved n-step buffer from the user.
    The committed SAC, TD3 and TQC agents train with n-step returns."""
    need("rl_zoo3")
    need("sb3_contrib")
    root = Path(__file__).resolve().parents[1] / "training" / "agents"
    code = "import roller_racer.lab.zoo\nfrom sb3_contrib import TQC\n"
    code += "from stable_baselines3 import SAC, TD3\n"
    for algo in ("sac", "td3", "tqc"):
        model = root / algo / "RollerRacer-v0_1" / "RollerRacer-v0.zip"
        code += f"print({algo.upper()}.load({str(model)!r}, device='cpu').n_steps)\n"
    argv = [sys.executable, "-W", "default", "-c", code]
    r = subprocess.run(argv, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "n_steps" not in r.stderr, r.stderr[-2000:]
    assert all(int(n) > 1 for n in r.stdout.split()), r.stdout  # they do use n-step returns
