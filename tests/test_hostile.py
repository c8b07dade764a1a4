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

from roller_racer import RollerRacerEnv, RollerRacerVectorEnv, _core, analysis
from roller_racer.cli import main as cli_main
from roller_racer.env import ENV_DEFAULTS
from roller_racer.sb3 import RollerRacerVecEnv

nan, inf = float("nan"), float("inf")
BASE = _core.default_params()
EXE = Path(sys.executable).parent / "roller-racer"

# --- 1. sizes that cannot be allocated; panics -------------------------------------------

HUGE = [2**40, 2**44, 2**48, 2**52, 2**56, 2**60, 2**62, 2**63 - 1, 2**63, 2**64 - 1]
MAKERS = {
    "core": lambda n: _core.BatchCore(n, 0),
    "vector": lambda n: RollerRacerVectorEnv(num_envs=n),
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
        assert env._renderer._trace.nbytes == envs * expect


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


HEADER, ROWS = 24, 12
RECORD = ROWS * 8 + 8 + 1 + 32 + 8 + 16 + 12 * 8
ROW = {"p": 0, "phi": 1, "phid": 2, "psi": 3, "x": 4, "y": 5}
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


@pytest.mark.parametrize("where", list(CLASSES))
@pytest.mark.parametrize("name", KEYWORDS)
def test_every_refusal_of_a_keyword_names_it(where, name):
    if where == "core" and name == "render_mode":
        pytest.skip("the core has no render mode")
    if where == "env" and name in ("num_envs", "max_episode_steps", "seed"):
        pytest.skip("not a keyword of the single env")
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
