"""The Gymnasium contract of RollerRacerEnv and RollerRacerVectorEnv."""

from __future__ import annotations

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import roller_racer
from roller_racer import Limits, RacerParams, RollerRacerEnv, RollerRacerVectorEnv

from numpy_oracle import TABLE_II, Oracle


def bang_bang(k: int, n: int | None = None) -> np.ndarray:
    """Full rate, reversing every 25 steps (a 1 s period)."""
    a = 1.0 if (k // 25) % 2 == 0 else -1.0
    return np.full((1,) if n is None else (n, 1), a, dtype=np.float32)


def rollout(env: RollerRacerEnv, seed: int, steps: int) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, *_ = env.step(bang_bang(k))
        out.append(obs)
    return np.array(out)


# --- spaces and registration ---------------------------------------------------------


@pytest.mark.parametrize("phase_clock", [None, 1.0])
def test_spaces_dtypes_and_shapes(phase_clock):
    env = RollerRacerEnv(phase_clock=phase_clock)
    dim = 6 if phase_clock is None else 8
    assert env.observation_space.shape == (dim,)
    assert env.observation_space.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1, 1, (1,), np.float32)
    assert env.observation_space.high[0] == np.float32(0.8)
    assert env.observation_space.high[1] == np.float32(10.0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (dim,) and obs.dtype == np.float32
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert obs.shape == (dim,) and obs.dtype == np.float32
    assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
    venv = RollerRacerVectorEnv(num_envs=3, phase_clock=phase_clock)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, dim) and obs.dtype == np.float32
    assert venv.action_space.shape == (3, 1)
    obs, r, term, trunc, _ = venv.step(venv.action_space.sample())
    assert obs.shape == (3, dim) and r.shape == (3,) and r.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_


@pytest.mark.filterwarnings("ignore:.*infinity")
def test_gymnasium_env_checker_passes():
    check_env(RollerRacerEnv())
    check_env(RollerRacerEnv(action_mode="position", phase_clock=1.0, render_mode="rgb_array"))
    # the prototype's imperfections: the noisy observation stays within its (unbounded) space
    check_env(
        RollerRacerEnv(phi_offset=0.01, phi_offset_spread=0.01, obs_noise=0.01, action_delay=2)
    )


def test_registration_make_and_time_limit():
    env = gym.make("RollerRacer-v0")
    assert isinstance(env.unwrapped, RollerRacerEnv)
    assert env.spec.max_episode_steps == 1000
    env.reset(seed=0)
    for k in range(1000):
        _, _, term, trunc, _ = env.step(bang_bang(k))
        assert not term
        assert trunc == (k == 999)


def test_make_with_module_prefix_needs_no_import():
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'roller_racer' not in sys.modules\n"
        "env = gym.make('roller_racer:RollerRacer-v0')\n"
        "print(type(env.unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "RollerRacerEnv"


def test_make_vec_returns_the_native_vector_env():
    envs = gym.make_vec("RollerRacer-v0", num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(envs, RollerRacerVectorEnv)
    assert envs.num_envs == 5
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    same = gym.make_vec(
        "RollerRacer-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=AutoresetMode.SAME_STEP,
        action_mode="position",
    )
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP


# --- seeding and determinism ---------------------------------------------------------


def test_same_seed_same_trajectory_and_different_seeds_differ():
    a = rollout(RollerRacerEnv(), 3, 200)
    b = rollout(RollerRacerEnv(), 3, 200)
    c = rollout(RollerRacerEnv(), 4, 200)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_vector_env_matches_single_envs_with_the_same_seeds():
    n, steps = 6, 150
    venv = RollerRacerVectorEnv(num_envs=n, max_episode_steps=None)
    obs, _ = venv.reset(seed=100)
    vec = [obs]
    for k in range(steps):
        acts = np.array([[np.sin(0.3 * k + i)] for i in range(n)], dtype=np.float32)
        obs, *_ = venv.step(acts)
        vec.append(obs)
    vec = np.array(vec)
    for i in range(n):
        env = RollerRacerEnv()
        obs, _ = env.reset(seed=100 + i)
        single = [obs]
        for k in range(steps):
            obs, *_ = env.step(np.array([np.sin(0.3 * k + i)], dtype=np.float32))
            single.append(obs)
        np.testing.assert_array_equal(vec[:, i], np.array(single), err_msg=f"env {i}")


def test_vector_env_seed_lists():
    venv = RollerRacerVectorEnv(num_envs=3)
    obs_list, _ = venv.reset(seed=[7, 8, 9])
    obs_int, _ = RollerRacerVectorEnv(num_envs=3).reset(seed=7)
    np.testing.assert_array_equal(obs_list, obs_int)
    with pytest.raises(ValueError, match="3 entries"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=-1)
    with pytest.raises(ValueError, match=r"seed\[1\]"):
        venv.reset(seed=[1, -2, 3])


# --- autoreset -----------------------------------------------------------------------


def test_next_step_autoreset_step_by_step():
    venv = RollerRacerVectorEnv(num_envs=2, max_episode_steps=4)
    single = RollerRacerEnv()
    obs, _ = venv.reset(seed=11)
    s_obs, _ = single.reset(seed=11)
    np.testing.assert_array_equal(obs[0], s_obs)
    for k in range(4):
        obs, r, term, trunc, _ = venv.step(bang_bang(k, 2))
        s_obs, s_r, *_ = single.step(bang_bang(k))
        np.testing.assert_array_equal(obs[0], s_obs)
        assert r[0] == s_r
        assert list(trunc) == [k == 3] * 2 and not term.any()
    # the next step returns the reset observation, reward 0, no flags
    obs, r, term, trunc, info = venv.step(bang_bang(0, 2))
    s_obs, _ = single.reset()  # the single env's next draw from the same stream
    np.testing.assert_array_equal(obs[0], s_obs)
    assert list(r) == [0.0, 0.0] and not term.any() and not trunc.any()
    assert info["x"][0] == 0.0


def test_same_step_autoreset_step_by_step():
    venv = RollerRacerVectorEnv(
        num_envs=2, max_episode_steps=4, autoreset_mode=AutoresetMode.SAME_STEP
    )
    single = RollerRacerEnv()
    venv.reset(seed=5)
    single.reset(seed=5)
    for k in range(4):
        obs, r, term, trunc, info = venv.step(bang_bang(k, 2))
        s_obs, s_r, _, _, s_info = single.step(bang_bang(k))
        assert r[0] == s_r
        if k < 3:
            np.testing.assert_array_equal(obs[0], s_obs)
            assert "final_obs" not in info
    assert trunc.all()
    np.testing.assert_array_equal(info["final_obs"][0], s_obs)
    assert info["_final_obs"].all()
    assert info["final_info"]["x"][0] == s_info["x"]
    assert info["x"][0] == 0.0
    s_reset, _ = single.reset()
    np.testing.assert_array_equal(obs[0], s_reset)


def test_partial_reset_with_reset_mask():
    venv = RollerRacerVectorEnv(num_envs=3)
    venv.reset(seed=0)
    for k in range(10):
        before, *_ = venv.step(bang_bang(k, 3))
    obs, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs[[0, 2]], before[[0, 2]])
    assert venv.state_dict(1)["steps"] == 0 and venv.state_dict(0)["steps"] == 10


# --- info and reward -------------------------------------------------------------------


def test_info_keys_and_reward_terms():
    env = RollerRacerEnv(ctrl_cost_weight=0.01)
    _, info = env.reset(seed=0)
    keys = {"x", "y", "speed", "reward_forward", "reward_ctrl", "numerical_failure"}
    assert set(info) == keys
    _, r, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert set(info) == keys
    assert r == pytest.approx(info["reward_forward"] + info["reward_ctrl"], abs=1e-15)
    assert info["reward_ctrl"] == pytest.approx(-0.01 * 0.25)
    assert info["numerical_failure"] is False
    venv = RollerRacerVectorEnv(num_envs=2)
    venv.reset(seed=0)
    *_, vinfo = venv.step(bang_bang(0, 2))
    assert keys <= set(vinfo) and all(vinfo["_" + k].all() for k in keys)


# --- the kernel against an independent NumPy step ------------------------------------


@pytest.mark.parametrize("offset", [0.0, 0.04])
@pytest.mark.parametrize("dynamics", ["derived", "printed"])
@pytest.mark.parametrize("mode", ["velocity", "position"])
def test_kernel_step_matches_an_independent_numpy_step(dynamics, mode, offset):
    # with an offset, one drawn per episode within 0.02 of it: the drive (its limits and
    # position mode) works in the drive's angle, the dynamics in the true one
    spread = 0.02 if offset else 0.0
    env = RollerRacerEnv(
        dynamics=dynamics,
        action_mode=mode,
        reset_noise_scale=0.3,
        phi_offset=offset,
        phi_offset_spread=spread,
    )
    oracle = Oracle(TABLE_II, dynamics)
    env.reset(seed=2)
    drawn = env.state_dict()["phi_offset"]
    assert abs(drawn - offset) <= spread and (drawn != offset) == bool(spread)
    rng = np.random.default_rng(0)
    at_limit = 0
    for k in range(120):
        st = env.state_dict()
        a = float(rng.uniform(-1.3, 1.3)) if k % 3 else float(np.sign(rng.normal()))
        expect, expect_r = oracle.step(st, a, mode=mode)
        obs, r, *_ = env.step(np.array([a], dtype=np.float64))
        got = env.state_dict()
        for key, v in expect.items():
            assert got[key] == pytest.approx(v, abs=1e-12, rel=1e-12), (k, key)
        assert r == pytest.approx(expect_r, abs=1e-12)
        assert obs[0] == np.float32(got["phi"] - drawn)
        at_limit += abs(got["phi"] - drawn) > 0.8 - 1e-9
    assert at_limit > 0  # the drive's limit, moved by the offset, was reached


def test_dynamics_v1_dot_matches_the_spec_formula():
    rng = np.random.default_rng(1)
    for dynamics in ("derived", "printed"):
        oracle = Oracle(TABLE_II, dynamics)
        for _ in range(50):
            phi, phid, phidd, v1 = (
                rng.uniform(-0.8, 0.8),
                *rng.uniform(-10, 10, 2),
                rng.uniform(-1, 1),
            )
            got = roller_racer.dynamics.v1_dot(phi, phid, phidd, v1, dynamics=dynamics)
            assert got == pytest.approx(oracle.v1_dot(phi, phid, phidd, v1), rel=1e-12, abs=1e-12)
    params = RacerParams(m1=0.5, c2=0.08)
    oracle = Oracle(params.as_dict())
    assert roller_racer.dynamics.v1_dot(0.3, 2.0, 5.0, 0.1, params=params) == pytest.approx(
        oracle.v1_dot(0.3, 2.0, 5.0, 0.1), rel=1e-12
    )


# --- bad input -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action, match",
    [
        (np.array([np.nan], dtype=np.float32), "not finite"),
        (np.array([np.inf]), "not finite"),
        (np.array([-np.inf], dtype=np.float32), "not finite"),
        (np.array([0.1, 0.2], dtype=np.float32), "shape"),
        (np.array([[0.1]], dtype=np.float32), "shape"),
        (np.float32(0.5), "shape"),
        (np.array([1], dtype=np.int64), "dtype"),
        (np.array([True]), "dtype"),
        (["a"], "dtype"),
    ],
)
def test_bad_actions_raise_and_leave_the_state_untouched(action, match):
    env = RollerRacerEnv()
    env.reset(seed=0)
    env.step(np.array([0.7], dtype=np.float32))
    before = env.get_state()
    with pytest.raises(ValueError, match=match):
        env.step(action)
    assert env.get_state() == before


@pytest.mark.parametrize(
    "actions, match",
    [
        (np.array([[0.1], [np.nan], [0.0]], dtype=np.float32), r"action\[1\] is not finite"),
        (np.zeros((2, 1), dtype=np.float32), "shape"),
        (np.zeros((3,), dtype=np.float32), "shape"),
        (np.zeros((3, 1), dtype=np.int32), "dtype"),
    ],
)
def test_vector_env_bad_actions(actions, match):
    venv = RollerRacerVectorEnv(num_envs=3)
    venv.reset(seed=0)
    before = venv.get_state()
    with pytest.raises(ValueError, match=match):
        venv.step(actions)
    assert venv.get_state() == before


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(params=RacerParams), "params"),
        (dict(params={"m1": -1.0}), "m1"),
        (dict(params={"mass": 1.0}), "unknown"),
        (dict(limits={"phi_max": 1.8}), "phi_max"),
        (dict(limits={"phidd_max": 0.0}), "phidd_max"),
        (dict(dynamics="newtonian"), "dynamics"),
        (dict(action_mode="torque"), "action_mode"),
        (dict(reward_axis="north"), "reward_axis"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-1.0), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(heading_tau=0.0), "heading_tau"),
        (dict(ctrl_cost_weight=-1.0), "ctrl_cost_weight"),
        (dict(reset_noise_scale=float("nan")), "reset_noise_scale"),
        (dict(phase_clock=0.0), "phase_clock"),
        (dict(domain_randomization=1.5), "domain_randomization"),
        (dict(render_mode="human"), "render_mode"),
    ],
)
def test_invalid_options_raise_value_error_naming_the_problem(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RollerRacerEnv(**kwargs)
    with pytest.raises(ValueError, match=match):
        RollerRacerVectorEnv(num_envs=2, **kwargs)


def test_invalid_vector_options():
    with pytest.raises(ValueError, match="num_envs"):
        RollerRacerVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        RollerRacerVectorEnv(num_envs=2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="max_episode_steps"):
        RollerRacerVectorEnv(num_envs=2, max_episode_steps=0)


# --- parameters ------------------------------------------------------------------------


def test_params_defaults_are_table_ii_and_behave_as_values():
    p = RacerParams()
    assert p.as_dict() == TABLE_II
    assert Limits() == Limits(phi_max=0.8, phid_max=10.0, phidd_max=120.0)
    assert RacerParams(m1=0.7) == RacerParams(m1=0.7) != p
    assert "m1=0.61" in repr(p) and "phi_max=0.8" in repr(Limits())
    assert pickle.loads(pickle.dumps(p)) == p
    assert pickle.loads(pickle.dumps(Limits(phi_max=0.5))) == Limits(phi_max=0.5)
    for bad, field in [
        (dict(m1=0.0), "m1"),
        (dict(I2=-1.0), "I2"),
        (dict(c1=float("nan")), "c1"),
        (dict(k1=-0.1), "k1"),
        (dict(b2="x"), "b2"),
    ]:
        with pytest.raises(ValueError, match=field):
            RacerParams(**bad)
    with pytest.raises(ValueError, match="phi_max"):
        Limits(phi_max=1.8)
    with pytest.raises(ValueError, match="phid_max"):
        Limits(phid_max=-1.0)


def test_params_reach_the_kernel():
    heavy = RollerRacerEnv(params=RacerParams(m2=1.0), reset_noise_scale=0.0)
    light = RollerRacerEnv(reset_noise_scale=0.0)
    a, b = rollout(heavy, 0, 50), rollout(light, 0, 50)
    assert not np.array_equal(a, b)


def test_domain_randomization_draws_parameters_per_env_and_reset():
    venv = RollerRacerVectorEnv(num_envs=3, domain_randomization={"m1": 0.2, "c1": 0.1})
    venv.reset(seed=0)
    draws = [venv.env_params(i) for i in range(3)]
    assert len({d["m1"] for d in draws}) == 3
    for d in draws:
        assert abs(d["m1"] / 0.61 - 1) <= 0.2 and abs(d["c1"] / 0.19 - 1) <= 0.1
        assert d["m2"] == 0.33
    venv.reset()
    assert venv.env_params(0)["m1"] != draws[0]["m1"]


# --- rendering and pickling --------------------------------------------------------------


def _platform_centroid(frame: np.ndarray) -> np.ndarray:
    mask = np.all(frame == np.array([40, 70, 140], dtype=np.uint8), axis=-1)
    assert mask.sum() > 50, "platform 1 is not drawn"
    return np.argwhere(mask).mean(axis=0)


def test_render_draws_the_vehicle_and_it_moves():
    env = RollerRacerEnv(render_mode="rgb_array", reset_noise_scale=0.0)
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    c0 = _platform_centroid(first)
    gait = roller_racer.NSharpGait(0.8, 2)
    obs, state = env.step(np.zeros(1, dtype=np.float32))[0], None
    for _ in range(100):
        a, state = gait.predict(obs, state)
        obs, *_ = env.step(a)
    moved = env.state_dict()
    assert np.hypot(moved["x"], moved["y"]) > 0.05
    c1 = _platform_centroid(env.render())
    assert np.linalg.norm(c1 - c0) > 5, "the drawn platform did not move"
    venv = RollerRacerVectorEnv(num_envs=3, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 3 and all(f.shape == (480, 480, 3) for f in frames)
    assert RollerRacerEnv().render() is None


def test_pickling_keeps_the_exact_state():
    env = RollerRacerEnv(phase_clock=1.0, domain_randomization=0.1)
    env.reset(seed=9)
    for k in range(77):
        env.step(bang_bang(k))
    clone = pickle.loads(pickle.dumps(env))
    assert clone.get_state() == env.get_state()
    for k in range(200):
        a = env.step(bang_bang(k))
        b = clone.step(bang_bang(k))
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
    np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])
    venv = RollerRacerVectorEnv(num_envs=4)
    venv.reset(seed=1)
    venv.step(bang_bang(0, 4))
    vclone = pickle.loads(pickle.dumps(venv))
    np.testing.assert_array_equal(venv.step(bang_bang(1, 4))[0], vclone.step(bang_bang(1, 4))[0])


def test_set_state_rejects_foreign_states():
    a = RollerRacerEnv()
    a.reset(seed=0)
    b = RollerRacerEnv(dt=0.01)
    b.reset(seed=0)
    before = b.get_state()
    with pytest.raises(ValueError, match="different configuration"):
        b.set_state(a.get_state())
    with pytest.raises(ValueError, match="corrupted"):
        b.set_state(before[:-1] + bytes([before[-1] ^ 1]))
    assert b.get_state() == before


def test_trajectory_matches_an_adaptive_solver_over_20_s():
    """docs/dynamics.md §8: the integrated trajectory against solve_ivp (rtol 1e-11) for the same
    piecewise-constant rate: position error after 20 s below 1e-6 m. One substep per env
    step (h = 5 ms, the default substep), so the rate held over each substep is observed."""
    from scipy.integrate import solve_ivp

    env = RollerRacerEnv(dt=0.005, substeps=1, reset_noise_scale=0.2)
    env.reset(seed=1)
    oracle = Oracle(TABLE_II)
    s0 = env.state_dict()
    rates = []
    rng = np.random.default_rng(2)
    a = 0.0
    for k in range(4000):
        if k % 40 == 0:
            a = float(rng.uniform(-1, 1))
        env.step(np.array([a], dtype=np.float32))
        rates.append(env.state_dict()["phid"])
    end = env.state_dict()
    y = np.array([s0["p"], s0["phi"], s0["psi"], s0["x"], s0["y"]])
    for u in rates:
        sol = solve_ivp(
            lambda t, z, u=u: oracle.rhs(z[0], z[1], u, z[2]),
            (0.0, 0.005),
            y,
            method="DOP853",
            rtol=1e-11,
            atol=1e-13,
        )
        y = sol.y[:, -1]
    err = np.hypot(end["x"] - y[3], end["y"] - y[4])
    assert np.hypot(end["x"], end["y"]) > 1.0  # it went somewhere
    assert err < 1e-6, err


def test_docstring_arguments_table_matches_the_signature():
    """The manual's table restates the defaults: it must say what the constructor does."""
    import ast
    import inspect
    import re

    sig = inspect.signature(RollerRacerEnv.__init__).parameters
    rows = dict(re.findall(r"^\s*\| `(\w+)` \| ([^|]+) \|", RollerRacerEnv.__doc__ or "", re.M))
    assert set(rows) == set(sig) - {"self"}
    # params and limits default to None, meaning Table II and Limits()
    assert rows.pop("params").strip() == "Table II" and sig["params"].default is None
    assert rows.pop("limits").strip() == "`Limits()`" and sig["limits"].default is None
    for name, text in rows.items():
        assert ast.literal_eval(text.strip().strip("`")) == sig[name].default, name
