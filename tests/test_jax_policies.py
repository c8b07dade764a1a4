"""gSDE ported to SBX's PPO (``roller_racer.jax_policies``), against SB3's own
StateDependentNoiseDistribution (PyTorch) as the oracle."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from extras import need

need("stable_baselines3")
need("sbx")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3.common.distributions import StateDependentNoiseDistribution  # noqa: E402

from roller_racer.jax_policies import (  # noqa: E402
    GsdePPOPolicy,
    distribution,
    exploration_noise,
)
from roller_racer.sb3 import RollerRacerVecEnv  # noqa: E402

LATENT, ACTIONS, ROWS = 5, 2, 7


def sb3_gsde(mean, latent, log_std) -> StateDependentNoiseDistribution:
    """SB3's distribution as its ActorCriticPolicy builds it with use_sde (full_std, no
    expln, no squashing, features not learned)."""
    d = StateDependentNoiseDistribution(ACTIONS, full_std=True, use_expln=False)
    d.latent_sde_dim = LATENT
    return d.proba_distribution(th.tensor(mean), th.tensor(log_std), th.tensor(latent))


@pytest.fixture
def parts():
    rng = np.random.default_rng(4)
    mean = rng.normal(size=(ROWS, ACTIONS)).astype(np.float32)
    latent = np.tanh(rng.normal(size=(ROWS, LATENT))).astype(np.float32)
    log_std = rng.normal(-0.5, 0.4, size=(LATENT, ACTIONS)).astype(np.float32)
    return mean, latent, log_std


def test_the_action_density_and_entropy_are_sb3s(parts):
    mean, latent, log_std = parts
    actions = np.random.default_rng(5).normal(size=(ROWS, ACTIONS)).astype(np.float32)
    ours = distribution(jnp.asarray(mean), jnp.asarray(latent), jnp.asarray(log_std))
    theirs = sb3_gsde(mean, latent, log_std)
    np.testing.assert_allclose(
        np.asarray(ours.log_prob(actions)), theirs.log_prob(th.tensor(actions)).numpy(), rtol=1e-5
    )
    np.testing.assert_allclose(
        np.asarray(ours.entropy()), theirs.entropy().numpy(), rtol=1e-5, atol=1e-6
    )
    np.testing.assert_allclose(np.asarray(ours.mode()), mean)


def test_the_gradient_does_not_reach_the_features_through_the_scale(parts):
    """SB3's learn_features=False: the log-density's gradient in the latent is zero (the
    latent shapes only the variance here; the mean comes from its own arguments)."""
    mean, latent, log_std = parts
    actions = jnp.ones((ROWS, ACTIONS))

    def logp(z, s):
        return distribution(jnp.asarray(mean), z, s).log_prob(actions).sum()

    g_latent, g_std = jax.grad(logp, argnums=(0, 1))(jnp.asarray(latent), jnp.asarray(log_std))
    assert np.all(np.asarray(g_latent) == 0.0)
    assert np.abs(np.asarray(g_std)).max() > 1e-3  # the scale itself learns


def test_the_noise_is_sb3s_bmm_with_each_rows_matrix_fixed_by_the_key(parts):
    mean, latent, log_std = parts
    key = jax.random.PRNGKey(9)
    s = jnp.asarray(log_std)
    # the matrices the key draws, read back row by row through unit latents
    matrices = np.stack(
        [
            np.asarray(exploration_noise(jnp.tile(jnp.eye(LATENT)[i], (ROWS, 1)), s, key))
            for i in range(LATENT)
        ],
        axis=1,
    )  # (rows, latent, actions)
    theirs = sb3_gsde(mean, latent, log_std)
    theirs.exploration_matrices = th.tensor(matrices)
    expected = theirs.get_noise(th.tensor(latent)).numpy()
    np.testing.assert_allclose(
        np.asarray(exploration_noise(jnp.asarray(latent), s, key)), expected, rtol=1e-5, atol=1e-6
    )
    assert not np.allclose(matrices[0], matrices[1])  # a matrix per row (env)
    other = exploration_noise(jnp.asarray(latent), s, jax.random.PRNGKey(10))
    assert not np.allclose(np.asarray(other), expected)  # a new key, new matrices


def test_the_noise_has_the_variance_of_the_density(parts):
    """Over many keys, each row's noise has the variance the density gives it:
    latent**2 @ exp(log_std)**2 (a chi-square bound on the sample variance, 6 sigma)."""
    _, latent, log_std = parts
    n = 4000
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    draws = jax.vmap(lambda k: exploration_noise(jnp.asarray(latent), jnp.asarray(log_std), k))(
        keys
    )
    var = np.asarray(draws).var(axis=0)
    expected = (latent**2) @ np.exp(log_std) ** 2
    assert np.all(np.abs(var / expected - 1) < 6 * np.sqrt(2 / n))


def test_within_a_rollout_each_envs_noise_is_one_linear_map_of_its_features():
    """SBX's rollout loop with use_sde keeps its noise key: every action it stores is the mean
    plus the env's features times one matrix for the whole rollout; the next rollout draws
    new ones."""
    from sbx import PPO

    n_envs, n_steps, width = 2, 64, 8
    venv = RollerRacerVecEnv(n_envs, seed=3, action_mode="velocity")
    model = PPO(
        GsdePPOPolicy,
        venv,
        n_steps=n_steps,
        batch_size=64,
        n_epochs=1,
        use_sde=True,
        seed=0,
        policy_kwargs={"net_arch": [width, width]},
    )
    fitted = []
    for _ in range(2):
        params = model.policy.actor_state.params  # the rollout's policy (learn updates it after)
        model.learn(n_steps * n_envs, reset_num_timesteps=False)
        buf = model.rollout_buffer
        assert buf.generator_ready  # the update flattened it env by env: (env, step) order
        obs = buf.observations.reshape(n_envs, n_steps, -1)
        acts = buf.actions.reshape(n_envs, n_steps, -1)
        mats = []
        for e in range(n_envs):
            mean, latent, _ = model.policy.actor.__class__.apply(
                model.policy.actor, params, jnp.asarray(obs[e]), method="parts"
            )
            noise = acts[e] - np.asarray(mean)
            m, *_ = np.linalg.lstsq(np.asarray(latent, dtype=np.float64), noise, rcond=None)
            np.testing.assert_allclose(np.asarray(latent) @ m, noise, atol=1e-4)
            assert np.abs(noise).max() > 1e-2  # it explores
            mats.append(m)
        assert not np.allclose(mats[0], mats[1], atol=1e-3)  # each env its own matrix
        fitted.append(mats[0])
    assert not np.allclose(fitted[0], fitted[1], atol=1e-3)  # each rollout new ones


def test_ortho_init_starts_the_layers_as_sb3s_ppo():
    from sbx import PPO

    venv = RollerRacerVecEnv(2, action_mode="velocity")
    model = PPO(GsdePPOPolicy, venv, n_steps=16, batch_size=32, use_sde=True, seed=1)
    p = model.policy.actor_state.params["params"]
    for name, gain in (("hidden_0", np.sqrt(2)), ("hidden_1", np.sqrt(2)), ("action_net", 0.01)):
        w = np.asarray(p[name]["kernel"])  # (in, out): orthogonal columns or rows, times gain
        small = w.T @ w if w.shape[0] >= w.shape[1] else w @ w.T
        np.testing.assert_allclose(small, gain**2 * np.eye(len(small)), atol=1e-5)
        assert np.all(np.asarray(p[name]["bias"]) == 0.0)
    assert np.all(np.asarray(p["log_std"]) == 0.0)  # log_std_init, SB3's PPO default
    v = model.policy.vf_state.params["params"]
    out = np.asarray(v[sorted(v)[-1]]["kernel"])  # the value layer: gain 1
    np.testing.assert_allclose(out.T @ out, np.eye(1), atol=1e-5)


def test_joint_clipping_scales_both_gradients_as_torchs_clip_grad_norm():
    """JointClipPPO's update against SBX's own: with plain SGD the step is -lr times the
    gradient, so SBX's unclipped update (max_grad_norm out of reach) gives the gradients of
    both networks, and the joint update must step by those gradients as torch's
    clip_grad_norm_ leaves them, clipped as one set; with the norm in reach, unchanged."""
    import optax
    from sbx import PPO

    from roller_racer.jax_policies import _joint_update

    lr, n = 0.1, 128
    venv = RollerRacerVecEnv(2, action_mode="velocity")
    model = PPO(
        GsdePPOPolicy,
        venv,
        n_steps=64,
        batch_size=n,
        use_sde=True,
        seed=2,
        learning_rate=lr,
        max_grad_norm=1e9,
        policy_kwargs={"optimizer_class": optax.sgd, "net_arch": [16, 16]},
    )
    rng = np.random.default_rng(8)
    a, v = model.policy.actor_state, model.policy.vf_state
    batch = {
        "observations": rng.normal(size=(n, 6)).astype(np.float32),
        "actions": rng.normal(size=(n, 1)).astype(np.float32),
        "advantages": rng.normal(size=n).astype(np.float32),
        "returns": rng.normal(size=n).astype(np.float32),
        "old_log_prob": rng.normal(-1.0, 0.3, size=n).astype(np.float32),
        "clip_range": 0.2,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
    }

    def flat(tree):
        return np.concatenate([np.ravel(x) for x in jax.tree_util.tree_leaves(tree)])

    def grads(states):
        new_a, new_v = states
        return [
            (flat(a.params) - flat(new_a.params)) / lr,
            (flat(v.params) - flat(new_v.params)) / lr,
        ]

    (sbx_states, _) = PPO._one_update(actor_state=a, vf_state=v, **batch)
    g = grads(sbx_states)
    total = np.sqrt(sum((x.astype(np.float64) ** 2).sum() for x in g))
    assert total > 0.1
    for max_norm in (0.25 * total, 4.0 * total):
        tensors = [th.tensor(x, dtype=th.float64, requires_grad=True) for x in g]
        for t, x in zip(tensors, g, strict=True):
            t.grad = th.tensor(x, dtype=th.float64)
        th.nn.utils.clip_grad_norm_(tensors, max_norm)
        (joint, _) = _joint_update(a, v, max_grad_norm=float(max_norm), **batch)
        # (the gradients come back from float32 parameters as differences over lr: to
        # about 1e-7 of the parameters' size over the step, 1e-3 of the smallest steps)
        for ours, t in zip(grads(joint), tensors, strict=True):
            np.testing.assert_allclose(ours, t.grad.numpy(), rtol=2e-3, atol=1e-6)
        scale = min(1.0, max_norm / (total + 1e-6))
        if scale < 1:  # both networks by one factor, not each to its own norm
            np.testing.assert_allclose(grads(joint)[1], scale * g[1], rtol=2e-3, atol=1e-6)


def crossq_actor(policy: Any, seed: int = 3) -> tuple[Any, Any, Any]:
    """An SBX CrossQ model's actor and its variables, the BatchRenorm statistics moved off
    their start (mean 0, variance 1) by one training-mode pass over a batch of states, and
    the model."""
    from sbx import CrossQ

    venv = RollerRacerVecEnv(2, action_mode="velocity")
    model = CrossQ(policy, venv, seed=seed, policy_kwargs={"net_arch": [16, 16]})
    state = model.policy.actor_state
    variables = {"params": state.params, "batch_stats": state.batch_stats}
    x = jnp.asarray(np.random.default_rng(seed).normal(1.0, 2.0, size=(64, 6)), jnp.float32)
    actor = model.policy.actor
    _, moved = apply(actor, variables, x, train=True, mutable=["batch_stats"])
    return actor, {"params": state.params, "batch_stats": moved["batch_stats"]}, model


def apply(module: Any, *args: Any, **kwargs: Any) -> Any:
    """flax's own ``apply`` of a module (SBX's policies jit theirs, without ``mutable``)."""
    import flax.linen as nn

    return nn.Module.apply(module, *args, **kwargs)


def action_distribution(actor: Any, variables: Any, x: np.ndarray, train: bool) -> Any:
    """An actor's distribution for the batch ``x``: in training mode (BatchRenorm by the
    batch's statistics, which it then updates) or not (by its running ones)."""
    if not train:
        return apply(actor, variables, jnp.asarray(x), train=False)
    return apply(actor, variables, jnp.asarray(x), train=True, mutable=["batch_stats"])[0]


def gaussian(dist: Any) -> tuple[np.ndarray, np.ndarray]:
    """The pre-squash mean and log-std of SBX's TanhTransformedDistribution."""
    base = dist.distribution
    return np.asarray(base.loc), np.log(np.asarray(base.stddev()))


def test_the_jax_crossq_mirror_actor_is_sbxs_actor_on_both_halves_combined():
    """The mirror actor's layers are SBX's own Actor's, in its order: SBX's Actor with the
    same variables, run on the batch and its mirror image in one batch, gives the two
    halves, whose odd part (of the mean) and even part (of the log-std) the mirror actor's
    distribution must be, in both BatchRenorm modes."""
    from sbx.crossq.policies import Actor

    from roller_racer.jax_policies import MirrorCrossQPolicy
    from roller_racer.policies import MIRROR_SIGN

    actor, variables, _ = crossq_actor(MirrorCrossQPolicy)
    sbx_actor = Actor(net_arch=[16, 16], action_dim=1)
    x = np.random.default_rng(6).normal(size=(9, 6)).astype(np.float32)
    both = np.concatenate([x, x * np.asarray(MIRROR_SIGN, np.float32)])
    for train in (False, True):
        mean, log_std = gaussian(action_distribution(actor, variables, x, train))
        m, s = gaussian(action_distribution(sbx_actor, variables, both, train))
        np.testing.assert_allclose(mean, 0.5 * (m[:9] - m[9:]), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(log_std, 0.5 * (s[:9] + s[9:]), rtol=1e-5, atol=1e-6)
        assert np.abs(m[:9] + m[9:]).max() > 1e-3  # SBX's own actor is not equivariant


def test_the_jax_crossq_mirror_policy_acts_with_the_mirror_and_saves_its_class(tmp_path):
    """pi(M s) = -pi(s) for the policy's deterministic action (the env's mirror, not the
    actor's internals), and a saved model loads as the same policy class and actions."""
    from sbx import CrossQ

    from roller_racer.jax_policies import MirrorCrossQPolicy
    from roller_racer.policies import MIRROR_SIGN

    actor, variables, model = crossq_actor(MirrorCrossQPolicy, seed=4)
    x = np.random.default_rng(7).normal(size=(9, 6)).astype(np.float32)
    mirrored = x * np.asarray(MIRROR_SIGN, np.float32)
    for train in (False, True):
        a = action_distribution(actor, variables, x, train)
        b = action_distribution(actor, variables, mirrored, train)
        scale = np.abs(np.asarray(a.mode())).max()
        assert scale > 1e-2
        np.testing.assert_allclose(np.asarray(b.mode()), -np.asarray(a.mode()), atol=1e-6)
    model.save(tmp_path / "m.zip")
    loaded = CrossQ.load(tmp_path / "m.zip")
    assert type(loaded.policy) is MirrorCrossQPolicy
    np.testing.assert_array_equal(
        loaded.predict(x, deterministic=True)[0], model.predict(x, deterministic=True)[0]
    )
    with pytest.raises(ValueError, match="no actor_class"):
        CrossQ(MirrorCrossQPolicy, RollerRacerVecEnv(2), policy_kwargs={"actor_class": object})
    with pytest.raises(ValueError, match="obs_sign must be 6 values"):
        CrossQ(MirrorCrossQPolicy, RollerRacerVecEnv(2), policy_kwargs={"obs_sign": [1.0]})
