"""The goal-reaching env (RollerRacerGoal-v0): the Gymnasium goal-env contract, the rewards
against computations of the test's own, both autoreset modes, seeds and state."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import roller_racer
from roller_racer import RollerRacerGoalEnv, RollerRacerGoalVectorEnv
from roller_racer.analysis import optimal_stroke

from extras import need

#: goals within a second or two of driving, so that episodes end on reaching them
NEAR = {"goal_min_distance": 0.6, "goal_max_distance": 1.5}


def swing(k: int, n: int) -> np.ndarray:
    """A swing of the hinge, a different phase per env."""
    return np.sin(0.25 * (k + 7 * np.arange(n)))[:, None].astype(np.float32)


def test_the_gymnasium_checker_passes_and_the_spaces_are_the_goal_envs():
    check_env(RollerRacerGoalEnv())
    check_env(RollerRacerGoalEnv(goal_reward="sparse", phase_clock=1.0, **NEAR))
    env = RollerRacerGoalEnv()
    assert set(env.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    assert env.observation_space["observation"].shape == (6,)
    assert env.observation_space["desired_goal"].shape == (2,)
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space
    np.testing.assert_array_equal(obs["achieved_goal"], [0.0, 0.0])  # P starts at the origin
    # the desired goal is the world's goal turned into platform 1's frame at the reset
    psi0 = env.state_dict()["psi"]
    c, s = np.cos(psi0), np.sin(psi0)
    gx, gy = info["goal"]
    np.testing.assert_allclose(obs["desired_goal"], [gx * c + gy * s, gy * c - gx * s], atol=1e-12)
    assert 5.0 <= np.hypot(gx, gy) <= 20.0
    assert info["distance"] == pytest.approx(np.hypot(gx, gy), rel=1e-12)
    assert not info["is_success"] and "time_score" not in info


def test_make_and_make_vec_give_the_goal_envs_with_the_tasks_time_limit():
    env = gym.make("RollerRacerGoal-v0")
    assert isinstance(env.unwrapped, RollerRacerGoalEnv)
    assert env.spec is not None and env.spec.max_episode_steps == 3000
    envs = gym.make_vec("RollerRacerGoal-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, RollerRacerGoalVectorEnv)
    assert envs._batch.core.info_dim == len(roller_racer.env.INFO_FIELDS) + 11
    assert "RollerRacerGoal-v0" in roller_racer.GOAL_ENV_IDS
    assert "RollerRacerGoal-v0" not in roller_racer.ENV_IDS  # (the Box tasks' ids)


@pytest.mark.parametrize("reward", ["dense", "sparse"])
def test_compute_reward_gives_the_step_rewards_to_the_bit(reward):
    n = 32
    envs = RollerRacerGoalVectorEnv(num_envs=n, goal_reward=reward)
    obs, info = envs.reset(seed=3)
    goal = info["goal"].copy()
    xy = np.stack([info["x"], info["y"]], axis=1)
    for k in range(300):
        obs, r, term, trunc, info = envs.step(swing(k, n))
        assert not (term | trunc).any()
        again = envs.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert again.dtype == np.float64 and np.array_equal(again, r), k
        # against the world: the distance to the goal there, with hypot
        now = np.stack([info["x"], info["y"]], axis=1)
        d = np.hypot(*(goal - now).T)
        if reward == "dense":
            expected = (np.hypot(*(goal - xy).T) - d) / envs.dt + info["reward_ctrl"]
        else:
            expected = np.full(n, -1.0)  # (no control cost)
        np.testing.assert_allclose(r, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(info["distance"], d, rtol=1e-12)
        xy = now
    # a sequence of info dicts (SB3's replay buffer) and relabelled goals: a goal where P
    # ended is reached, and the dense reward is then the step's length over dt
    infos = [{k: v[i] for k, v in info.items() if not k.startswith("_")} for i in range(n)]
    relabelled = envs.compute_reward(obs["achieved_goal"], obs["achieved_goal"], infos)
    if reward == "sparse":
        np.testing.assert_array_equal(relabelled, 0.0)
        # it needs no info, as SB3's buffer passes it by default (empty dicts)
        np.testing.assert_array_equal(
            envs.compute_reward(obs["achieved_goal"], obs["desired_goal"], [{}] * n), r
        )
    else:
        step = np.hypot(*(obs["achieved_goal"] - info["achieved_goal_before"]).T)
        np.testing.assert_allclose(relabelled, step / envs.dt + info["reward_ctrl"], rtol=1e-12)
        assert (step > 0).all()
        with pytest.raises(ValueError, match="copy_info_dict=True"):
            envs.compute_reward(obs["achieved_goal"], obs["desired_goal"], [{}] * n)


def test_the_vector_env_is_single_envs_with_the_same_seeds():
    n = 3
    envs = RollerRacerGoalVectorEnv(
        num_envs=n, max_episode_steps=None, autoreset_mode=AutoresetMode.SAME_STEP, **NEAR
    )
    singles = [RollerRacerGoalEnv(**NEAR) for _ in range(n)]
    obs, info = envs.reset(seed=40)
    for i, e in enumerate(singles):
        o, s_info = e.reset(seed=40 + i)
        for key in o:
            np.testing.assert_array_equal(obs[key][i], o[key])
        np.testing.assert_array_equal(info["goal"][i], s_info["goal"])
    ends = 0
    for k in range(600):
        a = swing(k, n)
        obs, r, term, trunc, info = envs.step(a)
        for i, e in enumerate(singles):
            o, s_r, s_term, s_trunc, s_info = e.step(a[i])
            assert r[i] == s_r and term[i] == s_term and not trunc[i] and not s_trunc
            if s_term:  # reached: the vector env has begun the next episode, and so does e
                ends += 1
                for key in o:
                    np.testing.assert_array_equal(info["final_obs"][i][key], o[key])
                assert info["final_info"]["time_score"][i] == s_info["time_score"]
                o, s_info = e.reset()
            for key in o:
                np.testing.assert_array_equal(obs[key][i], o[key])
            np.testing.assert_array_equal(info["goal"][i], s_info["goal"])
    assert ends >= 3, ends


def _bound() -> float:
    return float(optimal_stroke()["speed"])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_reaching_the_goal_ends_the_episode_with_its_time_score(mode):
    n = 16
    envs = RollerRacerGoalVectorEnv(num_envs=n, autoreset_mode=mode, max_episode_steps=400, **NEAR)
    obs, info = envs.reset(seed=8)
    d0 = np.linalg.norm(obs["desired_goal"], axis=1)
    steps = np.zeros(n, dtype=int)
    pending = np.zeros(n, dtype=bool)  # NEXT_STEP: the env resets at this step
    reached = 0
    for k in range(800):
        obs, r, term, trunc, info = envs.step(swing(k, n))
        if mode == AutoresetMode.NEXT_STEP and pending.any():
            # the reset step: reward 0, a new goal, P back at the start
            assert (r[pending] == 0).all() and not (term | trunc)[pending].any()
            np.testing.assert_array_equal(obs["achieved_goal"][pending], 0.0)
            d0[pending] = np.linalg.norm(obs["desired_goal"][pending], axis=1)
            steps[pending] = 0
            steps[~pending] += 1
        else:
            steps += 1
        ended = (term | trunc).any()
        last = info["final_info"] if mode == AutoresetMode.SAME_STEP and ended else info
        won = term & last["is_success"] if ended else term
        for i in np.flatnonzero(won):
            reached += 1
            expected = d0[i] / _bound() / (steps[i] * envs.dt)
            assert last["time_score"][i] == pytest.approx(expected, rel=1e-12)
            assert last["_time_score"][i]
            assert last["distance"][i] <= 0.5
            if mode == AutoresetMode.SAME_STEP:
                f = info["final_obs"][i]
                assert np.hypot(*(f["desired_goal"] - f["achieved_goal"])) <= 0.5
                np.testing.assert_array_equal(obs["achieved_goal"][i], 0.0)  # the reset's
                assert not info["is_success"][i]
                d0[i] = np.linalg.norm(obs["desired_goal"][i])
                steps[i] = 0
        for i in np.flatnonzero(trunc & ~won):
            assert last["time_score"][i] == 0.0
            if mode == AutoresetMode.SAME_STEP:
                d0[i] = np.linalg.norm(obs["desired_goal"][i])
                steps[i] = 0
        pending = (term | trunc) if mode == AutoresetMode.NEXT_STEP else pending
    assert reached >= 5, reached


def test_the_state_round_trips_with_its_goal_and_pickles():
    env = RollerRacerGoalEnv()
    env.reset(seed=1)
    for k in range(20):
        env.step(swing(k, 1)[0])
    saved = env.get_state()
    twin = pickle.loads(pickle.dumps(env))
    other = RollerRacerGoalEnv()
    other.reset(seed=99)
    other.set_state(saved)
    for k in range(50):
        a = swing(k, 1)[0]
        o1, r1, *_, i1 = env.step(a)
        o2, r2, *_, i2 = other.step(a)
        o3, r3, *_, i3 = twin.step(a)
        assert r1 == r2 == r3
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
            np.testing.assert_array_equal(o1[key], o3[key])
        np.testing.assert_array_equal(i1["goal"], i2["goal"])
    # a nominal env's state is another configuration's
    nominal = roller_racer.RollerRacerEnv()
    with pytest.raises(ValueError, match="state"):
        other.set_state(nominal.get_state())


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_reward": "none"}, "goal_reward"),
        ({"goal_reward": "nonsense"}, "goal_reward"),
        ({"goal_radius": -1.0}, "goal_radius"),
        ({"goal_min_distance": 0.2}, "goal_min_distance"),
        ({"goal_max_distance": 1.0}, "goal_max_distance"),
        ({"goal_max_distance": float("nan")}, "goal_max_distance"),
        ({"goal_radius": "wide"}, "goal_radius"),
    ],
)
def test_bad_goal_options_raise_value_error_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RollerRacerGoalEnv(**kwargs)
    with pytest.raises(ValueError, match=match):
        RollerRacerGoalVectorEnv(num_envs=2, **kwargs)


def test_a_bad_action_raises_and_leaves_the_state_as_it_was():
    env = RollerRacerGoalEnv()
    env.reset(seed=2)
    before = env.get_state()
    for bad in (np.array([np.nan], dtype=np.float32), np.zeros(2, dtype=np.float32), [1]):
        with pytest.raises(ValueError):
            env.step(bad)
        assert env.get_state() == before
    with pytest.raises(TypeError):
        RollerRacerGoalEnv(reward_axis="fixed")  # fixed by the task: not a keyword


@pytest.mark.parametrize("reward", ["sparse", "dense"])
def test_sb3_checker_and_her_with_the_goal_env(reward):
    need("stable_baselines3")
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(RollerRacerGoalEnv(goal_reward=reward), warn=True)
    her = {"n_sampled_goal": 4, "goal_selection_strategy": "future"}
    if reward == "dense":  # the progress needs the step's info
        her["copy_info_dict"] = True
    model = SAC(
        "MultiInputPolicy",
        gym.wrappers.TimeLimit(RollerRacerGoalEnv(goal_reward=reward, **NEAR), 100),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs=her,
        learning_starts=200,
        batch_size=64,
        seed=0,
    )
    model.learn(400)
    sample = model.replay_buffer.sample(256)
    r = sample.rewards.numpy()[:, 0]
    if reward == "sparse":
        # -1 or 0, and goals relabelled to where P went are reached
        assert set(np.unique(r)) == {-1.0, 0.0}
        return
    # the progress toward each sample's goal (relabelled or not) from the step's start (its
    # observation's achieved goal) to its end, plus a control cost in [-1e-4, 0]; float32
    # tensors: a few 1e-5 m/s of rounding
    g = sample.observations["desired_goal"].numpy().astype(np.float64)
    start = sample.observations["achieved_goal"].numpy().astype(np.float64)
    end = sample.next_observations["achieved_goal"].numpy().astype(np.float64)
    progress = (np.hypot(*(g - start).T) - np.hypot(*(g - end).T)) / 0.02
    assert (r <= progress + 2e-4).all() and (r >= progress - 1e-4 - 2e-4).all()
    assert np.abs(progress).max() > 0.1  # the vehicle moved


# --- the reference controller (issue #29, item 2) -----------------------------------------


def _circle_radius(xy: np.ndarray) -> float:
    """The radius of the least-squares circle through points (n, 2) (Kasa's fit)."""
    x, y = xy[:, 0], xy[:, 1]
    a = np.stack([x, y, np.ones_like(x)], axis=1)
    c, *_ = np.linalg.lstsq(a, x**2 + y**2, rcond=None)
    cx, cy = c[0] / 2, c[1] / 2
    return float(np.sqrt(c[2] + cx**2 + cy**2))


def test_the_reference_controllers_curvature_is_that_of_the_env():
    """The slope the controller takes from the periodic regime (the analysis) against the
    circle the env's own steps drive at a fixed offset."""
    from roller_racer import GoalStroke, StrokeGait

    ctl = GoalStroke.from_analysis()
    offset = 0.05
    s = ctl.stroke

    class Offset(StrokeGait):  # the controller's stroke and tracking, about a fixed offset
        def phi(self, t):
            return super().phi(t) + offset

    gait = Offset(float(s.amplitude), float(s.peak), s.accel, gain=float(s.gain))
    env = roller_racer.RollerRacerEnv(reward_axis="fixed")
    obs, _ = env.reset(seed=0)
    st, xy = None, []
    for k in range(int(80 / env.dt)):
        a, st = gait.predict(obs, st)
        obs, *_, info = env.step(a)
        if k * env.dt >= 60:  # in the periodic regime: the last 20 s
            xy.append((info["x"], info["y"]))
    radius = _circle_radius(np.array(xy))
    expected = 1.0 / abs(ctl.kappa * offset)
    assert radius == pytest.approx(expected, rel=0.03), (radius, expected)
    assert ctl.kappa < 0  # a positive offset turns the vehicle clockwise


def test_the_reference_controller_reaches_goals_in_every_direction():
    from roller_racer import GoalStroke

    ctl = GoalStroke.from_analysis()
    n = 48
    envs = RollerRacerGoalVectorEnv(num_envs=n, max_episode_steps=3000)
    obs, _ = envs.reset(seed=[200000 + i for i in range(n)])
    bearing = np.degrees(np.arctan2(obs["desired_goal"][:, 1], obs["desired_goal"][:, 0]))
    assert (np.abs(bearing) > 150).any()  # goals behind among them
    st, done, won = None, np.zeros(n, bool), np.zeros(n, bool)
    for _ in range(3000):
        a, st = ctl.predict(obs, st)
        obs, _, term, trunc, info = envs.step(a)
        new = (term | trunc) & ~done
        won[new] = info["is_success"][new]
        done |= new
        if done.all():
            break
    assert done.all() and won.mean() >= 0.95, won.mean()
    # one observation alone, and a state that restarts with the episode
    single = RollerRacerGoalEnv()
    o, _ = single.reset(seed=1)
    a, s1 = ctl.predict(o)
    assert a.shape == (1,) and a.dtype == np.float32 and s1.shape == (7,)
    _, s2 = ctl.predict(o, s1, episode_start=np.array([True]))
    np.testing.assert_array_equal(s2, s1)


# --- the SB3 VecEnv of the goal task ---------------------------------------------------------


def test_the_sb3_goal_vecenv_is_the_gymnasium_vector_env_with_sb3s_conventions():
    need("stable_baselines3")
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    n = 4
    venv = RollerRacerGoalVecEnv(n, seed=60, max_episode_steps=200, **NEAR)
    ref = RollerRacerGoalVectorEnv(
        num_envs=n, max_episode_steps=200, autoreset_mode=AutoresetMode.SAME_STEP, **NEAR
    )
    obs = venv.reset()
    r_obs, _ = ref.reset(seed=60)
    ends = 0
    for k in range(600):
        a = swing(k, n)
        obs, rew, dones, infos = venv.step(a)
        r_obs, r_rew, term, trunc, r_info = ref.step(a)
        for key in obs:
            np.testing.assert_array_equal(obs[key], r_obs[key])
        np.testing.assert_array_equal(rew, r_rew.astype(np.float32))
        np.testing.assert_array_equal(dones, term | trunc)
        # HER's path to the reward: env_method, index 0, the steps' info dicts
        again = venv.env_method(
            "compute_reward",
            np.array(
                [
                    i["terminal_observation"]["achieved_goal"] if d else o
                    for i, d, o in zip(infos, dones, obs["achieved_goal"], strict=True)
                ]
            ),
            np.array(
                [
                    i["terminal_observation"]["desired_goal"] if d else o
                    for i, d, o in zip(infos, dones, obs["desired_goal"], strict=True)
                ]
            ),
            infos,
            indices=[0],
        )[0]
        np.testing.assert_array_equal(again, r_rew)
        for i in np.flatnonzero(dones):
            ends += 1
            final = infos[i]["terminal_observation"]
            for key in final:
                np.testing.assert_array_equal(final[key], r_info["final_obs"][i][key])
            assert infos[i]["time_score"] == r_info["final_info"]["time_score"][i]
            assert infos[i]["is_success"] == bool(term[i])
            assert infos[i]["TimeLimit.truncated"] == bool(trunc[i] and not term[i])
    assert ends >= 4, ends
    twin = pickle.loads(pickle.dumps(venv))
    a = swing(0, n)
    o1, *_ = venv.step(a)
    o2, *_ = twin.step(a)
    for key in o1:
        np.testing.assert_array_equal(o1[key], o2[key])


def test_her_trains_on_the_sb3_goal_vecenv():
    need("stable_baselines3")
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.vec_env import VecMonitor

    from roller_racer.sb3 import RollerRacerGoalVecEnv

    venv = VecMonitor(
        RollerRacerGoalVecEnv(4, seed=0, max_episode_steps=100, goal_reward="sparse", **NEAR),
        info_keywords=("is_success", "time_score"),
    )
    model = SAC(
        "MultiInputPolicy",
        venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=400,
        batch_size=64,
        seed=0,
    )
    model.learn(800)
    r = model.replay_buffer.sample(256).rewards
    assert set(np.unique(r)) == {-1.0, 0.0}
    assert len(model.ep_info_buffer) > 0
    assert {"is_success", "time_score"} <= set(model.ep_info_buffer[0])


@pytest.mark.parametrize("face", ["single", "vector", "sb3"])
def test_compute_reward_refuses_goals_that_are_not_finite_pairs_and_names_them(face):
    """A goal that enters after construction through ``compute_reward`` (HER's relabelling,
    issue #58, item 4): NaN, infinity, a shape that is not (..., 2) or goals that do not
    broadcast are ValueErrors naming the goal, in every face; finite goals still give the
    rewards (the sparse one: -1 away from the goal, 0 on it)."""
    if face == "single":
        env = gym.make("RollerRacerGoal-v0", goal_reward="sparse").unwrapped
    elif face == "vector":
        env = RollerRacerGoalVectorEnv(2, goal_reward="sparse")
    else:
        need("stable_baselines3")
        from roller_racer.sb3 import RollerRacerGoalVecEnv

        env = RollerRacerGoalVecEnv(2, goal_reward="sparse")
    here = np.zeros((2, 2))
    far = np.array([[10.0, 0.0], [0.0, 10.0]])
    np.testing.assert_array_equal(env.compute_reward(here, far, [{}, {}]), [-1.0, -1.0])
    np.testing.assert_array_equal(env.compute_reward(far, far, [{}, {}]), [0.0, 0.0])
    for bad, match in (
        (
            np.array([[np.nan, 0.0], [1.0, 1.0]]),
            r"desired_goal must be finite, got nan at index \(0, 0\)",
        ),
        (
            np.array([[1.0, 1.0], [1.0, np.inf]]),
            r"desired_goal must be finite, got inf at index \(1, 1\)",
        ),
        (np.zeros((2, 3)), r"desired_goal must be an array of \(x, y\) pairs"),
        (np.float64(1.0), r"desired_goal must be an array of \(x, y\) pairs"),
        ("north", r"desired_goal must be an array of \(x, y\) pairs"),
        (np.zeros((3, 2)), "shapes that do not broadcast"),
    ):
        with pytest.raises(ValueError, match=match):
            env.compute_reward(here, bad, [{}, {}])
    with pytest.raises(ValueError, match=r"achieved_goal must be finite, got -inf"):
        env.compute_reward(np.array([[-np.inf, 0.0], [0.0, 0.0]]), far, [{}, {}])
    env.close()


def test_the_sb3_goal_vecenv_builds_the_registered_task_it_is_named():
    """``RollerRacerGoalVecEnv(env_id="RollerRacerGoal-v1")`` is that task as registered
    (its phase clock: observations 6-7), the same observations as Gymnasium's vector env of
    the id from the same seeds; training on the id once built v0's env and trained a policy
    that could not run on v1. An id that is not a goal task is a ValueError naming them."""
    import gymnasium as gym

    from roller_racer.sb3 import RollerRacerGoalVecEnv

    for env_id, size in (("RollerRacerGoal-v0", 6), ("RollerRacerGoal-v1", 8)):
        venv = RollerRacerGoalVecEnv(3, seed=7, env_id=env_id)
        ours = venv.reset()
        theirs = gym.make_vec(env_id, 3, vectorization_mode="vector_entry_point")
        want, _ = theirs.reset(seed=7)
        assert ours["observation"].shape == (3, size)
        for key in ours:
            np.testing.assert_array_equal(ours[key], want[key])
        venv.close()
        theirs.close()
    with pytest.raises(ValueError, match="RollerRacerGoal-v0, RollerRacerGoal-v1"):
        RollerRacerGoalVecEnv(1, env_id="RollerRacer-v1")
