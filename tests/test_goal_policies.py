"""The goal task's policies (``roller_racer.goal_policies``): the extractor's view of the goal
against the world's, and the policies on SB3's algorithms (PPO; SAC with HER; TQC)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from roller_racer import RollerRacerGoalEnv
from roller_racer.goal_policies import GoalActorCriticPolicy, GoalFrameExtractor, GoalSACPolicy

from extras import need


def _tensors(obs: dict[str, np.ndarray]) -> dict[str, th.Tensor]:
    return {k: th.as_tensor(np.asarray(v, dtype=np.float32))[None] for k, v in obs.items()}


@pytest.mark.parametrize("clock", [None, 0.5])
def test_the_extractor_sees_the_goal_as_the_world_puts_it_in_platform_1s_frame(clock):
    """At every step of a swinging drive toward and around goals: the unit vector and the
    distance the extractor computes from the Dict (start frame, heading turned since the
    reset) are the world's goal less P, turned by platform 1's world heading psi."""
    env = RollerRacerGoalEnv(phase_clock=clock, goal_min_distance=1.0, goal_max_distance=3.0)
    ext = GoalFrameExtractor(env.observation_space)
    n = env.observation_space["observation"].shape[0]
    assert ext.features_dim == n + 3
    checked = 0
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for k in range(400):
            goal = np.asarray(info["goal"], dtype=np.float64)  # world frame
            p = np.array([info["x"], info["y"]])
            psi = env.state_dict()["psi"]
            c, s = np.cos(psi), np.sin(psi)
            r = goal - p
            body = np.array([c * r[0] + s * r[1], c * r[1] - s * r[0]])
            d = np.hypot(*body)
            f = ext(_tensors(obs))[0].numpy().astype(np.float64)
            np.testing.assert_allclose(f[n : n + 2], body / d, atol=2e-5)
            assert f[n + 2] == pytest.approx(d / 10.0, rel=2e-5, abs=1e-6)
            # the observation, scaled by its bounds (phi 0.8 rad, phid 10 rad/s) or by 1/2
            scale = [1 / 0.8, 1 / 10, 0.5, 0.5, 1, 1] + [1, 1] * (clock is not None)
            np.testing.assert_allclose(f[:n], obs["observation"] * np.array(scale), rtol=1e-6)
            checked += 1
            obs, _, term, trunc, info = env.step(np.array([np.sin(0.3 * k)], np.float32))
            if term or trunc:
                break
    assert checked > 300


def test_the_extractor_refuses_what_is_not_the_goal_envs_observation():
    box = spaces.Box(-1, 1, (2,))
    with pytest.raises(ValueError, match="'observation' of at least 6"):
        GoalFrameExtractor(
            spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        )
    env = RollerRacerGoalEnv()
    with pytest.raises(ValueError, match="distance_scale and rate_scale must be > 0"):
        GoalFrameExtractor(env.observation_space, distance_scale=0.0)


def test_ppo_trains_and_predicts_with_the_goal_policy():
    """PPO with ``GoalActorCriticPolicy`` on the task's SB3 VecEnv: its features are the
    extractor's, it trains a rollout, and the saved model predicts what it did before."""
    need("stable_baselines3")
    from stable_baselines3 import PPO

    from roller_racer.sb3 import RollerRacerGoalVecEnv

    venv = RollerRacerGoalVecEnv(4, seed=0, phase_clock=0.5)
    model = PPO(GoalActorCriticPolicy, venv, n_steps=64, batch_size=64, seed=0, device="cpu")
    assert isinstance(model.policy.features_extractor, GoalFrameExtractor)
    model.learn(256)
    obs = venv.reset()
    a, _ = model.predict(obs, deterministic=True)
    assert a.shape == (4, 1) and np.all(np.abs(a) <= 1)


def _her(**kw):
    """A goal VecEnv of short episodes and the keywords of an off-policy algorithm with
    HER's relabelling of the sparse reward."""
    from stable_baselines3 import HerReplayBuffer

    from roller_racer.sb3 import RollerRacerGoalVecEnv

    venv = RollerRacerGoalVecEnv(2, seed=0, max_episode_steps=40, goal_reward="sparse")
    return venv, dict(
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 2, "goal_selection_strategy": "future"},
        learning_starts=100,
        batch_size=32,
        seed=0,
        device="cpu",
    )


def test_sac_with_her_takes_the_goal_policy(tmp_path):
    """SAC with HER relabelling on the sparse reward and ``GoalSACPolicy``: it trains, and
    saves and loads with the extractor, predicting as before."""
    need("stable_baselines3")
    from stable_baselines3 import SAC

    venv, kw = _her()
    sac = SAC(GoalSACPolicy, venv, **kw)
    assert isinstance(sac.policy.actor.features_extractor, GoalFrameExtractor)
    sac.learn(300)
    sac.save(tmp_path / "sac.zip")
    again = SAC.load(tmp_path / "sac.zip", env=venv, device="cpu")
    obs = venv.reset()
    np.testing.assert_array_equal(
        sac.predict(obs, deterministic=True)[0], again.predict(obs, deterministic=True)[0]
    )


def test_tqc_with_her_takes_the_goal_policy(tmp_path):
    """TQC's ``GoalTQCPolicy`` (sb3-contrib, imported when asked for) with HER: it trains,
    saves and loads as that class."""
    need("sb3_contrib")
    from sb3_contrib import TQC

    from roller_racer import goal_policies

    venv, kw = _her()
    tqc = TQC(goal_policies.GoalTQCPolicy, venv, **kw)
    assert isinstance(tqc.policy.actor.features_extractor, GoalFrameExtractor)
    tqc.learn(200)
    tqc.save(tmp_path / "tqc.zip")
    assert (
        TQC.load(tmp_path / "tqc.zip", env=venv, device="cpu").policy.__class__.__name__
        == "GoalTQCPolicy"
    )


def _drive_single(ctl, seed: int, **kw) -> tuple[bool, float, float]:
    """One held-out goal driven in a single env, step by step: reached, time score, time."""
    from roller_racer.tasks import GOAL_TASKS

    env = RollerRacerGoalEnv(**kw)
    obs, _ = env.reset(seed=seed)
    state = None
    steps = GOAL_TASKS["RollerRacerGoal-v0"].max_episode_steps
    for k in range(1, steps + 1):
        a, state = ctl.predict({key: v[None] for key, v in obs.items()}, state)
        obs, _, term, _, info = env.step(np.asarray(a, np.float32)[0])
        if term:
            return bool(info["is_success"]), float(info["time_score"]), k * env.dt
    return False, 0.0, float("nan")


def test_goal_scores_are_the_single_envs_episodes_from_the_same_seeds():
    """``task_score.goal_scores`` (all goals in one vector env) gives each goal what the
    reference controller does in a single env reset with its seed: reached, the time score
    at the end (0 where not reached) and the time taken; the goal's distance and bearing are
    those of its desired goal."""
    from roller_racer import GoalStroke
    from roller_racer.lab.task_score import goal_scores

    n, seed = 3, 100_000
    res = goal_scores(GoalStroke.from_analysis(), "RollerRacerGoal-v0", n, seed)
    for i in range(n):
        won, score, secs = _drive_single(GoalStroke.from_analysis(), seed + i)
        assert res["success"][i] == won and res["score"][i] == score
        assert res["seconds"][i] == pytest.approx(secs, abs=1e-9)
        g = RollerRacerGoalEnv().reset(seed=seed + i)[0]["desired_goal"]
        assert res["distance"][i] == pytest.approx(np.hypot(*g), rel=1e-12)
        assert res["bearing"][i] == pytest.approx(np.degrees(np.arctan2(g[1], g[0])), rel=1e-12)
    assert res["success"].all()  # (the reference reaches all of its held-out goals)


def test_roller_racer_train_trains_on_the_goal_task_and_its_run_loads(tmp_path):
    """``roller-racer train`` with the goal task's config (shortened): the goal VecEnv, the
    goal policy, evaluations on goals (success and time scores) selecting the best model by
    their mean; the run loads as an agent whose policy takes the goal env's Dicts, and
    drives as the saved model does on them."""
    need("stable_baselines3")
    from stable_baselines3 import PPO

    from roller_racer.lab import agents, train
    from roller_racer.lab.cli import UserError
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    config = str(Path(__file__).resolve().parents[1] / "training" / "configs" / "ppo_goal.yaml")
    short = "total_timesteps=1024,num_envs=4,eval.every=512,eval.task.episodes=3"
    run = train.main(
        ["--config", config, "--set", short, "--runs-dir", str(tmp_path), "--run-name", "g"]
        + ["--no-progress-bar"]
    )
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["env"] == "RollerRacerGoal-v0" and metrics["final_steady_speed"] is None
    evals = metrics["evaluations"]
    assert len(evals) == 3 and all("steady_speed" not in e for e in evals)
    for e in evals:
        assert 0 <= e["task"]["success"] <= 1 and e["task"]["mean"] >= 0
    assert metrics["best_score"] == max(e["task"]["mean"] for e in evals)
    loaded = agents.load(run)
    assert loaded.env_kwargs == {"action_mode": "velocity", "phase_clock": 0.4867}
    venv = RollerRacerGoalVecEnv(3, seed=5, **loaded.env_kwargs)
    obs = venv.reset()
    model = PPO.load(run / "best_model.zip", device="cpu")
    np.testing.assert_array_equal(
        loaded.policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    with pytest.raises(UserError, match="a goal task's config needs eval.task"):
        train.main(
            ["--config", config, "--set", "eval.select=steady_speed", "--runs-dir", str(tmp_path)]
        )


def _filled_nstep_buffer(n_steps: int, gamma: float):
    """SAC's NStepHerReplayBuffer after 200 steps of 2 envs that train nothing: short,
    near goals (some reached, the rest timed out at 30 steps), the dense reward."""
    need("stable_baselines3")
    from stable_baselines3 import SAC

    from roller_racer.her import NStepHerReplayBuffer
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    venv = RollerRacerGoalVecEnv(
        2, seed=3, max_episode_steps=60, goal_min_distance=0.52, goal_max_distance=0.56
    )
    kw = {"n_steps": n_steps, "gamma": gamma, "copy_info_dict": True, "n_sampled_goal": 4}
    model = SAC(
        GoalSACPolicy,
        venv,
        replay_buffer_class=NStepHerReplayBuffer,
        replay_buffer_kwargs=kw,
        learning_starts=10**6,
        gamma=gamma,
        seed=0,
        device="cpu",
    )
    model.learn(600)
    return model.replay_buffer, venv


def test_the_nstep_her_buffer_sums_the_rewards_of_each_window_under_its_goal():
    """Every transition of a finished episode, under its own goal and under a relabelled
    one: the sample's reward is the discounted sum, walked here step by step, of the rewards
    of the next n steps or up to the episode's end (the stored ones for its own goal; for
    the other, the dense reward typed in from docs/tasks.md: the distance to the goal lost
    over the step per second, plus the control cost); its next observation, done and
    discount (gamma^m) are the window's last step's."""
    n, gamma = 5, 0.9
    buf, venv = _filled_nstep_buffer(n, gamma)
    rows, cols = np.nonzero(buf.ep_length > 0)
    assert len(rows) > 300
    ends = buf.dones[rows, cols].sum()
    assert ends >= 10 and (buf.timeouts[rows, cols] * buf.dones[rows, cols]).sum() < ends
    rng = np.random.default_rng(0)
    other = rng.uniform(-1, 1, (len(rows), 2))
    for relabelled in (False, True):
        goals = other if relabelled else buf.observations["desired_goal"][rows, cols]
        out = buf.n_step_samples(rows, cols, goals, relabelled)
        for i, (b, e) in enumerate(zip(rows, cols, strict=True)):
            total, j, m = 0.0, int(b), 0
            while True:  # j: the window's steps, m: how many
                if relabelled:
                    g = goals[i]
                    before = buf.observations["achieved_goal"][j, e]
                    after = buf.next_observations["achieved_goal"][j, e]
                    r = (np.hypot(*(g - before)) - np.hypot(*(g - after))) / venv.dt
                    r += buf.infos[j, e]["reward_ctrl"]
                else:
                    r = float(buf.rewards[j, e])
                total += gamma**m * r
                m += 1
                if buf.dones[j, e] or m == n:
                    break
                j += 1
            assert out.rewards[i, 0].item() == pytest.approx(total, rel=1e-5, abs=1e-5)
            assert out.discounts[i, 0].item() == pytest.approx(gamma**m, rel=1e-6)
            done = buf.dones[j, e] * (1 - buf.timeouts[j, e])
            assert out.dones[i, 0].item() == done
            np.testing.assert_array_equal(
                out.next_observations["achieved_goal"][i].numpy(),
                buf.next_observations["achieved_goal"][j, e],
            )
            np.testing.assert_array_equal(
                out.next_observations["desired_goal"][i].numpy(), goals[i]
            )


def test_the_one_step_nstep_her_buffer_is_hers_and_sac_trains_with_n_steps():
    """With n_steps 1 the buffer's samples of its own goals are SB3's HerReplayBuffer's to
    the bit (discount gamma); its ``sample`` passes the n-step discounts on to SAC, which
    trains with them; a gamma other than the algorithm's is refused by the config check."""
    from stable_baselines3 import HerReplayBuffer

    buf, venv = _filled_nstep_buffer(1, 0.99)
    rows, cols = np.nonzero(buf.ep_length > 0)
    mine = buf._get_real_samples(rows, cols)
    hers = HerReplayBuffer._get_real_samples(buf, rows, cols)
    for f in ("actions", "dones", "rewards"):
        assert th.equal(getattr(mine, f), getattr(hers, f)), f
    for k in hers.next_observations:
        assert th.equal(mine.next_observations[k], hers.next_observations[k])
    assert th.all(mine.discounts == np.float32(0.99))
    buf, venv = _filled_nstep_buffer(4, 0.9)
    s = buf.sample(64)
    assert s.discounts.shape == (64, 1) and set(np.unique(s.discounts.numpy())) <= {
        np.float32(0.9**m) for m in range(1, 5)
    }
    from roller_racer.lab.train import replay_buffer_class

    with pytest.raises(ValueError, match="must be the algorithm's gamma"):
        replay_buffer_class(
            {
                "replay_buffer_class": "NStepHerReplayBuffer",
                "gamma": 0.999,
                "replay_buffer_kwargs": {"gamma": 0.99},
            }
        )


def test_a_sac_her_run_of_the_goal_task_loads_as_an_agent_without_its_buffer(tmp_path):
    """``roller-racer train`` with ``sac_her_goal.yaml`` (shortened: no update yet): the run
    loads as an agent (SB3 asks for an env to build a HER model's buffer; the agent's
    policy only drives, and is loaded with a one-transition plain buffer), and it acts as
    the model SB3 loads with the env and its n-step HER buffer."""
    from stable_baselines3 import SAC

    from roller_racer.her import NStepHerReplayBuffer
    from roller_racer.lab import agents, train
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    config = str(Path(__file__).resolve().parents[1] / "training" / "configs" / "sac_her_goal.yaml")
    short = "total_timesteps=400,eval.every=200,eval.task.episodes=2,hyperparams.buffer_size=2000"
    run = train.main(
        ["--config", config, "--set", short, "--runs-dir", str(tmp_path), "--run-name", "s"]
        + ["--no-progress-bar"]
    )
    loaded = agents.load(run)
    venv = RollerRacerGoalVecEnv(2, seed=5, **loaded.env_kwargs)
    model = SAC.load(run / "best_model.zip", env=venv, device="cpu")
    assert model.replay_buffer_class is NStepHerReplayBuffer
    obs = venv.reset()
    np.testing.assert_array_equal(
        loaded.policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
