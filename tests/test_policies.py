"""The mirror-equivariant policy (``roller_racer.policies``): the symmetry it claims, checked
against the mirror of the env itself, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO

from roller_racer.policies import MIRROR_SIGN, MirrorActorCriticPolicy, default_sign
from roller_racer.sb3 import RollerRacerVecEnv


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
    sb3_contrib = pytest.importorskip("sb3_contrib")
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
