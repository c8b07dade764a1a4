"""The SB3 adapter: same-step reset, terminal observations, wrappers, PPO."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from roller_racer import RollerRacerEnv
from roller_racer.sb3 import RollerRacerVecEnv

from extras import need


def actions(k: int, n: int) -> np.ndarray:
    return np.full((n, 1), 1.0 if (k // 25) % 2 == 0 else -1.0, dtype=np.float32)


def test_single_env_passes_sb3_env_checker():
    sb3_check_env(RollerRacerEnv(), warn=True)
    sb3_check_env(RollerRacerEnv(phase_clock=1.0, action_mode="position"), warn=True)
    sb3_check_env(
        RollerRacerEnv(phi_offset=0.01, backlash=0.02, obs_noise=0.01, action_delay=2), warn=True
    )


def test_terminal_observation_is_the_true_last_observation():
    n, T = 3, 30
    venv = RollerRacerVecEnv(num_envs=n, max_episode_steps=T)
    venv.seed(21)
    obs = venv.reset()
    singles = [RollerRacerEnv() for _ in range(n)]
    first = [e.reset(seed=21 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(first))
    for k in range(T):
        obs, rew, dones, infos = venv.step(actions(k, n))
        ref = [e.step(actions(k, n)[i]) for i, e in enumerate(singles)]
        assert rew.dtype == np.float32
        np.testing.assert_allclose(rew, [r[1] for r in ref], rtol=1e-6)
        if k < T - 1:
            assert not dones.any()
            np.testing.assert_array_equal(obs, np.array([r[0] for r in ref]))
    assert dones.all()
    for i in range(n):
        np.testing.assert_array_equal(infos[i]["terminal_observation"], ref[i][0])
        assert infos[i]["TimeLimit.truncated"] is True
    # the returned observation is already the next episode's first one
    np.testing.assert_array_equal(obs, np.array([e.reset()[0] for e in singles]))


def test_attr_and_method_plumbing():
    venv = RollerRacerVecEnv(num_envs=4, dt=0.01)
    assert venv.get_attr("dt") == [0.01] * 4
    assert venv.get_attr("dt", indices=[1, 2]) == [0.01, 0.01]
    assert venv.env_is_wrapped(VecNormalize) == [False] * 4
    venv.set_attr("some_flag", 3)
    assert venv.get_attr("some_flag") == [3] * 4
    with pytest.raises(ValueError, match="all envs"):
        venv.set_attr("some_flag", 1, indices=[0])
    states = venv.env_method("get_state", indices=[0])
    assert len(states) == 1 and isinstance(states[0], bytes)
    assert venv.seed(5) == [5, 6, 7, 8]
    a = venv.reset()
    b = RollerRacerVecEnv(num_envs=4, dt=0.01, seed=5).reset()
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="unknown env keyword"):
        RollerRacerVecEnv(num_envs=2, friction=1.0)
    with pytest.raises(ValueError, match="not finite"):
        venv.step(np.full((4, 1), np.nan, dtype=np.float32))


def test_works_under_vecnormalize_and_vecmonitor():
    venv = VecNormalize(VecMonitor(RollerRacerVecEnv(num_envs=2, max_episode_steps=40, seed=0)))
    venv.reset()
    episodes = 0
    for k in range(100):
        obs, rew, dones, infos = venv.step(actions(k, 2))
        assert np.all(np.isfinite(obs))
        episodes += sum("episode" in info for info in infos)
    assert episodes == 4  # two envs, two 40-step episodes each within 100 steps
    assert venv.obs_rms.count > 100


def test_a_few_thousand_ppo_steps_run():
    venv = VecNormalize(RollerRacerVecEnv(num_envs=4, seed=0))
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=256,
        batch_size=256,
        n_epochs=2,
        seed=0,
        policy_kwargs=dict(net_arch=[32, 32]),
        device="cpu",
    )
    model.learn(total_timesteps=3072)
    assert model.num_timesteps >= 3072
    obs = venv.reset()
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (4, 1)


def test_get_attr_spec_answers_like_sb3s_own_vec_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv

    ours = RollerRacerVecEnv(num_envs=3, seed=0, max_episode_steps=500, dt=0.04)
    theirs = DummyVecEnv([lambda: gym.make("RollerRacer-v0", max_episode_steps=500)] * 3)
    a, b = ours.get_attr("spec"), theirs.get_attr("spec")
    assert len(a) == len(b) == 3
    assert all(s.id == b[0].id == "RollerRacer-v0" for s in a)
    assert a[0].max_episode_steps == b[0].max_episode_steps == 500
    assert a[0].kwargs["dt"] == 0.04
    assert ours.get_attr("spec", indices=[1])[0] is a[0]


def test_render_fps_is_one_frame_per_env_step():
    from roller_racer import RollerRacerVectorEnv

    for dt in (0.02, 0.05, 0.01):
        for env in (
            RollerRacerEnv(dt=dt),
            RollerRacerVectorEnv(num_envs=2, dt=dt),
            RollerRacerVecEnv(num_envs=2, dt=dt),
        ):
            assert env.metadata["render_fps"] == pytest.approx(1.0 / dt)
    # the class attribute is not changed by an instance
    assert RollerRacerEnv.metadata["render_fps"] == 50


@pytest.mark.parametrize(
    ("algo", "kwargs"),
    [
        ("ppo", {}),
        ("ppo", {"use_sde": True}),
        ("a2c", {}),
        ("sac", {"use_sde": True}),
        ("td3", {}),
        ("tqc", {}),
        ("crossq", {}),
    ],
)
def test_normalized_policy_predicts_what_sb3s_predict_does(algo, kwargs):
    """NormalizedPolicy's shortcut against SB3's own ``model.predict`` on the normalised
    observations: the same actions, bit for bit, for one observation and a batch, in
    both modes, and after the policy was put back in training mode (CrossQ's batch norm
    answers differently there, so a missed switch to eval mode shows)."""
    from roller_racer.sb3 import NormalizedPolicy, algorithm_class

    if algo in ("tqc", "crossq"):
        need("sb3_contrib")
    venv = VecNormalize(RollerRacerVecEnv(num_envs=3, seed=0))
    rng = np.random.default_rng(1)
    for _ in range(50):  # statistics away from the identity
        venv.step(rng.uniform(-1, 1, (3, 1)).astype(np.float32))
    venv.training = False
    model = algorithm_class(algo)("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
    policy = NormalizedPolicy(model, venv)
    raw = (rng.normal(size=(5, 6)) * [0.5, 5, 2, 4, 0.7, 0.7]).astype(np.float32)
    import torch as th

    for deterministic in (True, False):
        for obs in (raw, raw[0]):
            model.policy.set_training_mode(True)
            th.manual_seed(3)
            got, state = policy.predict(obs, deterministic=deterministic)
            th.manual_seed(3)
            want, _ = model.predict(venv.normalize_obs(obs), deterministic=deterministic)
            assert state is None and got.shape == want.shape
            np.testing.assert_array_equal(got, want)


def test_bound_reward_scale_divides_each_envs_reward_by_its_own_vehicles_bound():
    """Two identical randomised VecEnvs, one wrapped: each step's reward is the raw one over
    the bound of the vehicle that step ran on (asked of the raw env before the step, so an
    episode's last step keeps the old vehicle and the next one has the new): the speed of
    its best stroke, solved here from the vehicle's parameters."""
    from roller_racer.analysis import optimal_stroke
    from roller_racer.sb3 import BoundRewardScale

    kw = dict(num_envs=3, seed=5, domain_randomization=0.2, max_episode_steps=40, score_from=0.2)
    raw, scaled = RollerRacerVecEnv(**kw), BoundRewardScale(RollerRacerVecEnv(**kw), floor=0.3)
    raw.reset(), scaled.reset()

    def bound(p):
        return max(optimal_stroke(p, None, 0.0)["speed"], 0.3)

    vehicles = [raw.env_params(i) for i in range(3)]
    bounds = [bound(p) for p in vehicles]
    ends = 0
    for k in range(100):
        a = actions(k, 3)
        _, r_raw, done, _ = raw.step(a)
        _, r_scaled, done2, _ = scaled.step(a)
        np.testing.assert_array_equal(done, done2)
        assert r_scaled.dtype == r_raw.dtype == np.float32
        np.testing.assert_array_equal(r_scaled, (r_raw / np.array(bounds)).astype(np.float32))
        for i in np.flatnonzero(done):
            ends += 1
            assert raw.env_params(int(i)) != vehicles[i]  # a new vehicle
            vehicles[i] = raw.env_params(int(i))
            bounds[i] = bound(vehicles[i])
    assert ends == 6 and len(set(bounds)) == 3 and min(bounds) > 0.3


def test_bound_reward_scale_floors_the_bound_and_refuses_bad_input():
    from roller_racer.sb3 import BoundRewardScale

    kw = dict(seed=1, min_bound=0.1)
    raw, big = RollerRacerVecEnv(2, **kw), BoundRewardScale(RollerRacerVecEnv(2, **kw), 100)
    raw.reset(), big.reset()
    for k in range(30):
        r, s = raw.step(actions(k, 2))[1], big.step(actions(k, 2))[1]
        np.testing.assert_array_equal(s, (r.astype(np.float64) / 100.0).astype(np.float32))
    for floor in (0, -1.0, float("nan"), True, "x"):
        with pytest.raises(ValueError, match=r"floor \(m/s\) must be (finite and > 0|a real)"):
            BoundRewardScale(RollerRacerVecEnv(1, min_bound=0.1), floor)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="divides by the bound the env measures: set score_from"):
        BoundRewardScale(RollerRacerVecEnv(1, domain_randomization=0.1))
    from stable_baselines3.common.vec_env import DummyVecEnv

    with pytest.raises(TypeError, match="RollerRacerEnvs, not DummyVecEnv"):
        BoundRewardScale(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    with pytest.raises(ValueError, match=r"index must be in \[0, 2\)"):
        raw.env_params(2)


def test_bound_reward_scale_reads_the_vehicles_of_single_envs_as_of_its_own_vec_env():
    """make_vec_env's DummyVecEnv of RollerRacerEnvs (rl-zoo3's enjoy builds one): the same
    vehicles, with the same seeds, give the same bounds as on the native VecEnv."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from roller_racer.sb3 import BoundRewardScale

    dr = dict(domain_randomization=0.1, min_bound=0.1)
    native = BoundRewardScale(RollerRacerVecEnv(2, seed=3, **dr))
    dummy = BoundRewardScale(DummyVecEnv([lambda: RollerRacerEnv(**dr) for _ in range(2)]))
    dummy.seed(3)
    native.reset(), dummy.reset()
    assert len(set(native.bound)) == 2
    np.testing.assert_array_equal(native.bound, dummy.bound)


def test_native_vec_env_builds_the_goal_vecenv_that_steps_as_the_dummy_one(tmp_path):
    """``make_vec_env(..., vec_env_cls=native_vec_env)`` of goal envs (rl-zoo3's hook):
    one ``RollerRacerGoalVecEnv`` under a VecMonitor, seeded as SB3 seeds a DummyVecEnv of
    the single envs, which it steps as: the same Dict observations, rewards, ends and
    terminal observations, across episodes (short goals, reached or timed out)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from roller_racer.sb3 import RollerRacerGoalVecEnv, native_vec_env

    spec = gym.spec("RollerRacerGoal-v0")
    kw = {"max_episode_steps": 60, "goal_min_distance": 0.6, "goal_max_distance": 1.0}

    def build(cls, d):
        return make_vec_env(
            lambda **k: spec.make(**k),
            n_envs=3,
            seed=7,
            env_kwargs=kw,
            monitor_dir=str(d),
            vec_env_cls=cls,
        )

    native, dummy = build(native_vec_env, tmp_path / "a"), build(DummyVecEnv, tmp_path / "b")
    assert isinstance(native, VecMonitor) and isinstance(native.venv, RollerRacerGoalVecEnv)
    o1, o2 = native.reset(), dummy.reset()
    for k in o2:
        np.testing.assert_array_equal(o1[k], o2[k])
    ends = 0
    for t in range(200):
        a = np.sin(0.3 * t + np.arange(3))[:, None].astype(np.float32)
        (o1, r1, d1, i1), (o2, r2, d2, i2) = native.step(a), dummy.step(a)
        for k in o2:
            np.testing.assert_array_equal(o1[k], o2[k])
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            if "terminal_observation" in y:
                for k in y["terminal_observation"]:
                    np.testing.assert_array_equal(
                        x["terminal_observation"][k], y["terminal_observation"][k]
                    )
                ends += 1
    assert ends >= 6
