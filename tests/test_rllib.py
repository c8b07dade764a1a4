"""Ray RLlib (new API stack): PPO with the native vector env in env runner processes, on a
local Ray (on a cluster started by ``ray start``: test_ray_cluster); the Tune seed sweep
example; the ablation's changes; the benchmark's RLlib entry.
Needs the ``rllib`` extra (``make test`` runs this file in .venv-rllib, gymnasium 1.2.2)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

ray = need("ray")
need("ray.rllib")

from roller_racer.lab import rllib  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def test_the_steady_speed_callback_measures_the_tail_displacement():
    dt, n = 0.02, 5000
    t = np.arange(n + 1) * dt
    # a path along a line at 30 degrees whose speed grows: x(t) = (t + t^2 / 200) (cos, sin)
    s = t + t**2 / 200
    infos = [{"x": float(si * np.cos(0.5)), "y": float(si * np.sin(0.5))} for si in s]
    logged = {}
    rewards = [0.001 * i for i in range(n + 1)]  # the reward of step i: i / 1000
    episode = SimpleNamespace(get_infos=lambda: infos, get_rewards=lambda: rewards)
    env = SimpleNamespace(unwrapped=SimpleNamespace(dt=dt))
    logger = SimpleNamespace(log_value=lambda k, v, **kw: logged.setdefault(k, v))
    rllib.SteadySpeed().on_episode_end(episode=episode, metrics_logger=logger, env=env)
    T = n * dt
    expected = ((T - (T - 60)) + (T**2 - (T - 60) ** 2) / 200) / 60
    assert logged["steady_speed"] == pytest.approx(expected, rel=1e-9)
    # the mean of the last 3000 rewards, i = n - 2999 .. n: their middle value / 1000
    assert logged["reward_rate"] == pytest.approx((n - 1499.5) / 1000, rel=1e-12)
    # 60 s: not longer than the tail
    short = SimpleNamespace(get_infos=lambda: infos[:3000], get_rewards=lambda: rewards[:3000])
    logged.clear()
    rllib.SteadySpeed().on_episode_end(episode=short, metrics_logger=logger, env=env)
    assert logged == {}


@pytest.fixture(scope="module")
def local_ray():
    from roller_racer.lab.grid import init_ray

    init_ray(num_cpus=2)
    yield
    ray.shutdown()


def test_a_local_ray_is_on_loopback_alone(local_ray):
    """The lab's own Ray (``grid.init_ray``: the benchmark's RLlib entry, ``roller-racer
    rllib`` without --address, the tests): its node, a worker and this driver report
    loopback addresses, and none of the processes it started listens on another address
    (issue #59). Ray's switch is put back after it started."""
    import os

    import loopback
    from ray._private import ray_constants

    from roller_racer.lab.grid import RAY_CLUSTER_SWITCH

    addresses = [n["NodeManagerAddress"] for n in ray.nodes() if n["Alive"]]
    worker = ray.get(ray.remote(lambda: ray.util.get_node_ip_address()).remote())
    assert addresses and not loopback.not_loopback([*addresses, worker])
    assert not loopback.not_loopback([ray.util.get_node_ip_address()])
    ports = loopback.listening(loopback.descendants(os.getpid()))
    names = {Path(f"/proc/{p}/comm").read_text().strip() for p, _, _ in ports}
    assert {"gcs_server", "raylet"} <= names, names
    assert not loopback.not_loopback(a for _, a, _ in ports), ports
    assert ray_constants.ENABLE_RAY_CLUSTER and RAY_CLUSTER_SWITCH not in os.environ


def test_ppo_trains_with_the_native_vector_env_in_an_env_runner(local_ray):
    config = rllib.ppo_config(num_env_runners=1, num_envs_per_env_runner=4, eval_seconds=70)
    algo = config.build_algo()
    try:
        remote = algo.env_runner_group.foreach_env_runner(
            lambda r: (
                type(r.env).__name__,
                type(r.env.env).__name__,
                type(r.env.unwrapped).__name__,
                r.env.num_envs,
                r.env.unwrapped.spec.id,
            ),
            local_env_runner=False,
        )
        # the shipped config: the native vector env under Gymnasium's NormalizeReward (and
        # RLlib's own DictInfoToList around it)
        assert remote == [
            (
                "DictInfoToList",
                "NormalizeReward",
                "RollerRacerVectorEnv",
                4,
                "RollerRacerNormalizedReward-v0",
            )
        ]
        before = {k: v.copy() for k, v in algo.get_module().get_state().items()}
        steps = []
        for _ in range(2):
            r = algo.train()
            steps.append(r["env_runners"]["num_env_steps_sampled_lifetime"])
        assert steps == [512 * 4, 2 * 512 * 4]
        after = algo.get_module().get_state()
        assert any(not np.array_equal(before[k], after[k]) for k in before)
        speed = rllib.evaluate(algo)
        # a speed was logged (the callback measured the episode: test above); NaN if none
        assert np.isfinite(speed)
        # the evaluation episode is eval_seconds long (70 s / 0.02 s), not a training
        # episode (5000 steps): RLlib had run it on the training runner's env
        r = algo.evaluate()["env_runners"]
        assert r["episode_len_mean"] == 3500 and r["num_episodes"] == 1
    finally:
        algo.stop()


def test_the_tune_seed_sweep_example_runs_one_trial_per_seed(tmp_path):
    if ray.is_initialized():
        ray.shutdown()
    cmd = [sys.executable, str(ROOT / "training" / "rllib_seeds.py"), "--seeds", "0,1"]
    cmd += ["--iterations", "1", "--num-envs-per-env-runner", "4", "--eval-seconds", "70"]
    cmd += ["--storage", str(tmp_path)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    rows = json.loads(run.stdout.strip().splitlines()[-1])
    assert [r["seed"] for r in rows] == [0, 1]
    assert all(r["env_steps"] == 512 * 4 and np.isfinite(r["steady_speed"]) for r in rows)


def test_each_change_of_the_ablation_sets_what_it_names():
    """``ppo_config(changes=...)``: each of the six changes sets SB3's value of what it names
    and leaves the rest of the shipped config as it is; an unknown one is refused."""
    base = rllib.ppo_config(changes=())
    assert rllib.ppo_config().env == rllib.ENV_NORMALIZED  # the shipped config: SHIPPED
    assert rllib.SHIPPED == ("normalize_reward",)
    assert (base.use_kl_loss, base.grad_clip, base.vf_loss_coeff, base.clip_param) == (
        True,
        None,
        1.0,
        0.3,
    )
    assert base.env == rllib.ENV and not base.model_config.get("free_log_std", False)
    # separate policy and value networks, as SB3's: RLlib's PPOConfig has them already
    assert base.model_config["vf_share_layers"] is False
    want = {
        "no_kl": ("use_kl_loss", False),
        "grad_clip": ("grad_clip", 0.5),
        "vf_coeff": ("vf_loss_coeff", 0.5),
        "clip_0.2": ("clip_param", 0.2),
    }
    for change, (attr, value) in want.items():
        c = rllib.ppo_config(changes=(change,))
        assert getattr(c, attr) == value, change
        for other, (a, _) in want.items():
            if other != change:
                assert getattr(c, a) == getattr(base, a), (change, other)
        assert c.env == rllib.ENV and c.train_batch_size_per_learner == 8192
    assert rllib.ppo_config(changes=("free_log_std",)).model_config["free_log_std"] is True
    assert rllib.ppo_config(changes=("normalize_reward",)).env == rllib.ENV_NORMALIZED
    assert set(rllib.CHANGES) == set(want) | {"free_log_std", "normalize_reward"}
    with pytest.raises(ValueError, match="unknown change"):
        rllib.ppo_config(changes=("nosuch",))


def test_the_normalised_reward_env_steps_the_same_vehicles_and_scales_every_reward_alike():
    """The env of ``normalize_reward`` is the native vector env under Gymnasium's
    ``NormalizeReward``: its vehicles move as the plain env's do, and at each step every
    env's reward is the plain one over one positive factor shared by all envs."""
    import gymnasium as gym

    import roller_racer

    n = 4
    norm = gym.make_vec(rllib.ENV_NORMALIZED, num_envs=n, vectorization_mode="vector_entry_point")
    plain = roller_racer.RollerRacerVectorEnv(n)
    norm.reset(seed=3), plain.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        _, r_norm, *_, i_norm = norm.step(a)
        _, r_plain, *_, i_plain = plain.step(a)
        np.testing.assert_array_equal(i_norm["x"], i_plain["x"])
        ratio = r_plain / r_norm
        assert np.all(ratio > 0) and np.allclose(ratio, ratio[0], rtol=1e-5)
    assert abs(ratio[0] - 1.0) > 0.1  # it did normalise


def test_each_evaluation_reports_its_own_episode_not_an_average_over_the_run():
    """Through RLlib's own MetricsLogger, reduced after each evaluation as RLlib reduces it:
    the second evaluation reports its own episode's speed (RLlib's default for a logged
    value is an exponential average over all of them, which kept a run's periodic
    evaluations near its first: 0.27 of the bound where the policy made 1.00)."""
    from ray.rllib.utils.metrics.metrics_logger import MetricsLogger

    dt, n = 0.02, 4000
    env = SimpleNamespace(unwrapped=SimpleNamespace(dt=dt))
    logger = MetricsLogger()
    seen = []
    for speed in (0.5, 2.0):  # two episodes at constant speeds along x
        infos = [{"x": speed * i * dt, "y": 0.0} for i in range(n + 1)]
        rewards = [speed] * n
        episode = SimpleNamespace(get_infos=lambda i=infos: i, get_rewards=lambda r=rewards: r)
        rllib.SteadySpeed().on_episode_end(episode=episode, metrics_logger=logger, env=env)
        seen.append(logger.reduce()["steady_speed"])
    assert [float(np.asarray(v)) for v in seen] == pytest.approx([0.5, 2.0], rel=1e-12)
