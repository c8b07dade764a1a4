"""The mirror-equivariant policy (``roller_racer.policies``): the symmetry it claims, checked
against the mirror of the env itself, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize

from roller_racer.policies import (
    MIRROR_SIGN,
    MirrorActorCriticPolicy,
    MirrorRunningMeanStd,
    default_sign,
)
from roller_racer.sb3 import RollerRacerVecEnv

from extras import need


def trained(policy, use_sde: bool, algo=A2C, n_obs: int = 6):
    kw = {"phase_clock": 1.0} if n_obs == 8 else {}
    model = algo(
        policy,
        RollerRacerVecEnv(4, seed=1, **kw),
        use_sde=use_sde,
        n_steps=16,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [32, 32]},
        **({"batch_size": 32} if algo is PPO else {}),
    )
    model.learn(640)  # the weights have moved from their initial values
    return model


def states(n_obs: int = 6) -> th.Tensor:
    """Observations of every kind: random ones (large, to reach the nets' nonlinear range)
    and a state that is its own mirror image (its odd components 0)."""
    g = th.Generator().manual_seed(5)
    x = th.randn(64, n_obs, generator=g) * th.tensor(
        [0.5, 6.0, 1.5, 5.0, 0.5, 0.5] + [0.7] * (n_obs - 6)
    )
    symmetric = x[:1].clone() * th.tensor(default_sign(n_obs)).clamp(min=0)
    return th.cat([x, symmetric])


def distribution(policy, x: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    d = policy.get_distribution(x).distribution
    return d.mean.detach().clone(), d.stddev.detach().clone(), policy.predict_values(x).detach()


def mirror_gap(policy, n_obs: int = 6) -> dict[str, float]:
    """How far pi(M s) is from -pi(s) and V(M s) from V(s), M being the env's mirror."""
    x = states(n_obs)
    m = th.tensor(default_sign(n_obs))
    mean, std, value = distribution(policy, x)
    mean_m, std_m, value_m = distribution(policy, x * m)
    a = th.linspace(-1.5, 1.5, len(x)).reshape(-1, 1)
    lp = policy.get_distribution(x).log_prob(a).detach()
    lp_m = policy.get_distribution(x * m).log_prob(-a).detach()
    return {
        "mean": float((mean + mean_m).abs().max()),
        "std": float((std - std_m).abs().max()),
        "log_prob": float((lp - lp_m).abs().max()),
        "value": float((value - value_m).abs().max()),
        "scale": float(mean.abs().max()),
    }


def test_the_mirror_is_a_symmetry_of_the_env():
    """The signs the policy uses are the env's own mirror: from rest, a random command and
    its negation drive mirrored observations and equal rewards (an independent check of
    MIRROR_SIGN: the kernel's own dynamics)."""
    zero = RollerRacerVecEnv(1, seed=0, reset_noise_scale=0.0)  # at rest: its own mirror
    zero_m = RollerRacerVecEnv(1, seed=0, reset_noise_scale=0.0)
    obs, obs_m = zero.reset(), zero_m.reset()
    m = np.array(MIRROR_SIGN, np.float32)
    g = np.random.default_rng(0)
    np.testing.assert_array_equal(obs * m, obs_m)
    for _ in range(300):
        a = g.uniform(-1, 1, (1, 1)).astype(np.float32)
        obs, r, *_ = zero.step(a)
        obs_m, r_m, *_ = zero_m.step(-a)
        np.testing.assert_allclose(obs * m, obs_m, rtol=0, atol=1e-6)
        np.testing.assert_allclose(r, r_m, rtol=1e-6, atol=1e-9)
    assert np.abs(obs[0, [0, 1, 3, 4]]).max() > 0.1  # the drive moved the odd components


@pytest.mark.parametrize("use_sde", [True, False], ids=["gsde", "white"])
@pytest.mark.parametrize("algo", [A2C, PPO], ids=["a2c", "ppo"])
def test_the_policy_is_equivariant_and_the_plain_one_is_not(use_sde, algo):
    gap = mirror_gap(trained(MirrorActorCriticPolicy, use_sde, algo).policy)
    assert gap["scale"] > 1e-2  # a mean that is not 0 everywhere
    assert gap["mean"] <= 1e-6 * gap["scale"] and gap["std"] == 0.0, gap
    assert gap["log_prob"] <= 1e-5 and gap["value"] <= 1e-5, gap
    # the check can fail: SB3's MlpPolicy trained the same way is not equivariant
    plain = mirror_gap(trained("MlpPolicy", use_sde, algo).policy)
    assert plain["mean"] > 1e-3 and plain["value"] > 1e-3, plain


def test_with_a_phase_clock_the_clock_is_left_as_it_is():
    policy = trained(MirrorActorCriticPolicy, True, n_obs=8).policy
    assert policy.obs_sign == MIRROR_SIGN + (1.0, 1.0)
    gap = mirror_gap(policy, 8)
    assert gap["mean"] <= 1e-6 * gap["scale"] and gap["value"] <= 1e-5, gap


def test_a_saved_model_loads_as_the_same_equivariant_policy(tmp_path):
    model = trained(MirrorActorCriticPolicy, True)
    model.save(tmp_path / "m.zip")
    loaded = A2C.load(tmp_path / "m.zip", device="cpu")
    assert type(loaded.policy) is MirrorActorCriticPolicy
    x = states()
    for a, b in zip(distribution(model.policy, x), distribution(loaded.policy, x), strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)
    assert mirror_gap(loaded.policy)["mean"] <= 1e-6


def test_a_fixed_scale_is_what_the_network_sees():
    """obs_scale s: the policy at x with scale s equals the policy at x / s with scale 1."""
    env = RollerRacerVecEnv(2)
    scale = (0.8, 10.0, 3.0, 10.0, 1.0, 1.0)
    th.manual_seed(0)
    a = MirrorActorCriticPolicy(
        env.observation_space, env.action_space, lambda _: 1e-3, obs_scale=scale
    )
    th.manual_seed(0)
    b = MirrorActorCriticPolicy(env.observation_space, env.action_space, lambda _: 1e-3)
    x = states()
    for u, v in zip(distribution(a, x), distribution(b, x / th.tensor(scale)), strict=True):
        th.testing.assert_close(u, v)


BOX6 = spaces.Box(-np.inf, np.inf, (6,), np.float32)
ACTION = spaces.Box(-1.0, 1.0, (1,), np.float32)


@pytest.mark.parametrize(
    "obs, action, kw, match",
    [
        (BOX6, ACTION, {"obs_sign": (1.0, -1.0)}, "obs_sign must be 6 values"),
        (BOX6, ACTION, {"obs_sign": (1.0, 0.0, 1.0, 1.0, 1.0, 1.0)}, "obs_sign"),
        (BOX6, ACTION, {"obs_scale": (1.0, 1.0, -1.0, 1.0, 1.0, 1.0)}, "obs_scale"),
        (BOX6, ACTION, {"obs_scale": (1.0, 1.0, np.nan, 1.0, 1.0, 1.0)}, "obs_scale"),
        (spaces.Box(-1, 1, (7,), np.float32), ACTION, {}, "7 values.*give obs_sign"),
        (spaces.Box(-1, 1, (24,), np.float32), ACTION, {}, "24 values"),  # 4 x 6 or 3 x 8
        (BOX6, spaces.Box(0.0, 1.0, (1,), np.float32), {}, "symmetric about 0"),
        (BOX6, spaces.Discrete(3), {}, "Box action"),
        (spaces.Discrete(3), ACTION, {}, "flat Box observation"),
    ],
)
def test_bad_arguments_are_value_errors_naming_them(obs, action, kw, match):
    with pytest.raises(ValueError, match=match):
        MirrorActorCriticPolicy(obs, action, lambda _: 1e-3, **kw)


def test_the_crossq_actor_is_equivariant_in_both_batch_norm_modes(tmp_path):
    """CrossQ's BatchRenorm normalises by the batch in training mode: the mirror actor runs
    a batch and its mirror image in one pass, so both halves are normalised alike."""
    sb3_contrib = need("sb3_contrib")
    from roller_racer.policies import MirrorCrossQPolicy

    def gaps(policy) -> list[tuple[float, float, float]]:
        x, m = states(), th.tensor(MIRROR_SIGN)
        out = []
        for training in (True, False):
            policy.set_training_mode(training)
            with th.no_grad():
                mean, log_std, _ = policy.actor.get_action_dist_params(x)
                mean_m, log_std_m, _ = policy.actor.get_action_dist_params(x * m)
            out.append(
                (
                    float((mean + mean_m).abs().max()),
                    float((log_std - log_std_m).abs().max()),
                    float(mean.abs().max()),
                )
            )
        policy.set_training_mode(False)
        return out

    def crossq(policy):
        model = sb3_contrib.CrossQ(
            policy,
            RollerRacerVecEnv(2, seed=1),
            learning_starts=64,
            batch_size=32,
            seed=0,
            device="cpu",
            policy_kwargs={"net_arch": [32, 32]},
        )
        model.learn(400)
        return model

    model = crossq(MirrorCrossQPolicy)
    for odd, even, scale in gaps(model.policy):
        assert scale > 1e-2 and odd <= 1e-6 * max(scale, 1.0) and even <= 1e-6, (odd, even)
    for odd, _, _ in gaps(crossq("MlpPolicy").policy):
        assert odd > 1e-3  # the check can fail: CrossQ's own actor is not equivariant
    model.save(tmp_path / "m.zip")
    loaded = sb3_contrib.CrossQ.load(tmp_path / "m.zip", device="cpu")
    assert type(loaded.policy) is MirrorCrossQPolicy
    x = states()
    loaded.policy.set_training_mode(False)
    th.testing.assert_close(
        loaded.policy.actor(x, deterministic=True), model.policy.actor(x, deterministic=True)
    )
    with pytest.raises(ValueError, match="gSDE"):
        sb3_contrib.CrossQ(MirrorCrossQPolicy, RollerRacerVecEnv(2), use_sde=True).predict(
            np.zeros((2, 6), np.float32)
        )


def driven_statistics(obs_rms) -> VecNormalize:
    """VecNormalize over 4 envs driven by a lopsided random command (phi's mean is then far
    from 0), its observation statistics ``obs_rms``."""
    vn = VecNormalize(RollerRacerVecEnv(4, seed=2), norm_reward=False)
    vn.obs_rms = obs_rms
    vn.reset()
    g = np.random.default_rng(3)
    for _ in range(400):
        vn.step(g.uniform(-0.5, 1.0, (4, 1)).astype(np.float32))
    return vn


def test_mirrored_statistics_are_those_of_the_observations_and_their_mirror_images():
    """Oracle: numpy's mean and variance of every batch together with its mirror image."""
    g = np.random.default_rng(0)
    m = np.array(MIRROR_SIGN)
    rms = MirrorRunningMeanStd(MIRROR_SIGN)
    batches = [g.normal(1.0, 2.0, (16, 6)) * [1, 5, 1, 4, 0.5, 0.5] for _ in range(40)]
    for b in batches:
        rms.update(b)
    both = np.concatenate([np.concatenate([b, b * m]) for b in batches])
    assert np.all(rms.mean[m < 0] == 0.0)  # exactly
    # the initial pseudo-count (1e-4) is all that separates them
    np.testing.assert_allclose(rms.mean, both.mean(axis=0), rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(rms.var, both.var(axis=0), rtol=1e-6)
    other = MirrorRunningMeanStd(MIRROR_SIGN)
    other.combine(rms)  # SB3's way of merging statistics goes through the same moments
    np.testing.assert_allclose(other.var, rms.var, rtol=1e-6)
    copy = rms.copy()
    assert type(copy) is MirrorRunningMeanStd and np.array_equal(copy.odd, rms.odd)
    assert np.array_equal(copy.mean, rms.mean) and np.array_equal(copy.var, rms.var)


def test_normalising_by_mirrored_statistics_commutes_with_the_mirror(tmp_path):
    """normalize(M s) = M normalize(s) exactly, also after VecNormalize's save and load;
    with VecNormalize's own statistics of the same drive it does not hold."""
    vn = driven_statistics(MirrorRunningMeanStd(MIRROR_SIGN))
    x, m = states().numpy() * 3.0, np.array(MIRROR_SIGN, np.float32)  # some beyond the clip
    np.testing.assert_array_equal(vn.normalize_obs(x * m), vn.normalize_obs(x) * m)
    vn.save(str(tmp_path / "vn.pkl"))
    loaded = VecNormalize.load(str(tmp_path / "vn.pkl"), RollerRacerVecEnv(1))
    assert type(loaded.obs_rms) is MirrorRunningMeanStd
    np.testing.assert_array_equal(loaded.normalize_obs(x * m), loaded.normalize_obs(x) * m)
    plain = driven_statistics(RunningMeanStd(shape=(6,)))
    assert abs(plain.obs_rms.mean[0]) > 0.05 * np.sqrt(plain.obs_rms.var[0])  # lopsided
    gap = np.abs(plain.normalize_obs(x * m) - plain.normalize_obs(x) * m).max()
    assert gap > 1e-2, gap


def test_train_normalises_a_mirror_policys_observations_symmetrically(tmp_path):
    """``roller-racer train`` with the mirror policy and VecNormalize's observations: the
    saved statistics are mirrored ones, and the trained agent, as ``compare`` and
    ``robustness`` load it, drives -a where it drives a (and the plain MlpPolicy does not)."""
    from roller_racer.lab import train
    from roller_racer.sb3 import load_policy

    argv = ["--algo", "ppo", "--total-timesteps", "2048", "--num-envs", "2", "--seed", "3"]
    argv += ["--runs-dir", str(tmp_path), "--no-progress-bar"]
    policy = "roller_racer.policies.MirrorActorCriticPolicy"
    x, m = states().numpy(), np.array(MIRROR_SIGN, np.float32)

    def gap(run) -> float:
        agent = load_policy(str(run / "model.zip"), str(run / "vecnormalize.pkl"), "ppo")
        a, a_m = agent.predict(x)[0], agent.predict(x * m)[0]
        assert np.abs(a).max() > 1e-2  # not 0 everywhere
        return float(np.abs(a + a_m).max())

    run = train.main(argv + ["--run-name", "mirror", "--set", f"policy={policy}"])
    vn = VecNormalize.load(str(run / "vecnormalize.pkl"), RollerRacerVecEnv(1))
    assert type(vn.obs_rms) is MirrorRunningMeanStd and vn.norm_obs
    assert np.all(vn.obs_rms.mean[m < 0] == 0.0) and vn.obs_rms.count > 2048
    assert gap(run) <= 1e-5
    assert gap(train.main(argv + ["--run-name", "plain"])) > 1e-3


def test_the_zoo_file_of_a_mirror_policy_on_normalised_observations_is_refused(tmp_path):
    """rl-zoo3 builds its own VecNormalize, with lopsided statistics: ``zoo-config`` says so
    rather than write a file that trains another policy; raw observations are fine."""
    import yaml

    from roller_racer.lab import agents
    from roller_racer.lab.cli import UserError

    cfg = yaml.safe_load((agents.CONFIGS / "ppo.yaml").read_text())
    cfg["policy"] = "roller_racer.policies.MirrorActorCriticPolicy"
    path = tmp_path / "mirror.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(UserError, match="normalize.norm_obs: false"):
        agents.main(["--config", str(path)])
    cfg["normalize"]["norm_obs"] = False
    path.write_text(yaml.safe_dump(cfg))
    entry = yaml.safe_load(agents.main(["--config", str(path)]))["RollerRacer-v0"]
    assert entry["policy"] == cfg["policy"] and entry["normalize"]["norm_obs"] is False
