"""What the sbx backend adds to SBX to make it SB3's (JAX: the ``sbx`` extra; imported only
by that backend): for PPO, gSDE (``GsdePPOPolicy``) and SB3's gradient clipping
(``JointClipPPO``); for CrossQ, the mirror actor of crossq.yaml (``MirrorCrossQPolicy``);
for every algorithm, SB3's initialisation (``torch_init``) and JAX's compilation cache
(``jax_compilation_cache``).

SBX's PPO takes ``use_sde`` but keeps its plain Gaussian: with the flag it holds one noise
draw per env for the rollout, a constant offset, not a noise that is a function of the
state. ``GsdePPOPolicy`` is SB3's generalised state-dependent exploration
(``stable_baselines3.common.distributions.StateDependentNoiseDistribution`` with SB3's
defaults: ``full_std``, no ``expln``, features not learned through the noise):

- the actor's last hidden layer ``z`` (after its activation) is the noise's input, and a
  learned ``log_std`` matrix (hidden width x actions, from ``log_std_init``) its scale;
- each env draws an exploration matrix ``E`` with entries ``N(0, exp(log_std)**2)`` at each
  rollout's start (and every ``sde_sample_freq`` steps, where set), and acts ``mu(s) + z(s) E``:
  within a rollout the noise is a fixed function of the state;
- the probability of an action is the Gaussian with mean ``mu(s)`` and variance
  ``(z(s)**2) @ exp(log_std)**2`` (+ 1e-6), ``z`` held constant for the gradient, so PPO's
  ratio and entropy are SB3's.

The draw of ``E`` rides on SBX's own noise key, which its rollout loop keeps fixed between
``reset_noise`` calls when ``use_sde`` is set: the matrices are drawn from it inside the
jitted step, so each step of a rollout finds the same ones.

``ortho_init`` (true by default, as in SB3's PPO) starts the layers as SB3's do: hidden
layers orthogonal with gain sqrt(2), the action layer 0.01, the value layer 1, biases zero
(SBX's own ``ortho_init`` sets only the action layer).

SB3's PPO clips the gradient of its one loss (policy, entropy and ``vf_coef`` times the value
loss) to ``max_grad_norm`` as a whole: where the value's gradient is large, the policy's step
shrinks with it. SBX's PPO keeps two optimisers and clips each network's gradient on its own.
``JointClipPPO`` (a config's ``grad_clip: joint``) scales both gradients by SB3's factor,
``min(1, max_grad_norm / (norm + 1e-6))`` of the norm over both, before each optimiser's own
clip (which then has nothing left to clip).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import tensorflow_probability.substrates.jax as tfp
from flax.training.train_state import TrainState
from gymnasium import spaces
from sbx import PPO
from sbx.common.distributions import TanhTransformedDistribution
from sbx.common.jax_layers import BatchRenorm
from sbx.common.policies import Flatten
from sbx.crossq.policies import Actor as CrossQActor
from sbx.crossq.policies import CrossQPolicy
from sbx.ppo.policies import CnnPolicy, PPOPolicy

from roller_racer.policies import checked_sign

tfd = tfp.distributions

#: SB3's StateDependentNoiseDistribution adds this to the variance
EPSILON = 1e-6


def _init(ortho: bool, gain: float) -> dict[str, Any]:
    if not ortho:
        return {}
    return {"kernel_init": nn.initializers.orthogonal(gain), "bias_init": nn.initializers.zeros}


class GsdeActor(nn.Module):
    """The actor: an MLP to the action mean, and the gSDE scale over its last hidden layer.
    Called, it returns the actions' distribution (what SBX's PPO update asks of an actor);
    ``parts`` returns the mean, the last hidden layer and ``log_std``."""

    action_dim: int
    net_arch: Sequence[int]
    log_std_init: float = 0.0
    activation_fn: Callable[[jnp.ndarray], jnp.ndarray] = nn.tanh
    ortho_init: bool = True
    # what SBX's PPOPolicy.build passes every actor class
    features_extractor: Any = None
    features_dim: int = 512

    def setup(self) -> None:
        if not self.net_arch:
            raise ValueError("gSDE's noise reads the actor's last hidden layer: net_arch is empty")
        if self.features_extractor is not None:
            raise ValueError("the gSDE policy takes vector observations (no features extractor)")
        self.flatten = Flatten()
        self.hidden = [nn.Dense(n, **_init(self.ortho_init, math.sqrt(2))) for n in self.net_arch]
        self.action_net = nn.Dense(self.action_dim, **_init(self.ortho_init, 0.01))
        self.log_std = self.param(
            "log_std",
            nn.initializers.constant(self.log_std_init),
            (self.net_arch[-1], self.action_dim),
        )

    def get_std(self) -> jnp.ndarray:
        return jnp.exp(self.log_std)

    def parts(self, x: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
        x = self.flatten(x)
        for layer in self.hidden:
            x = self.activation_fn(layer(x))
        return self.action_net(x), x, self.log_std

    def __call__(self, x: jnp.ndarray) -> tfd.Distribution:  # type: ignore[name-defined]
        mean, latent, log_std = self.parts(x)
        return distribution(mean, latent, log_std)


def distribution(mean: jnp.ndarray, latent: jnp.ndarray, log_std: jnp.ndarray) -> Any:
    """The Gaussian of the actions: mean ``mean``, variance ``latent**2 @ exp(log_std)**2``
    plus EPSILON, the latent held constant for the gradient (SB3's ``learn_features=False``)."""
    latent = jax.lax.stop_gradient(latent)
    variance = (latent**2) @ (jnp.exp(log_std) ** 2)
    return tfd.MultivariateNormalDiag(loc=mean, scale_diag=jnp.sqrt(variance + EPSILON))


def exploration_noise(latent: jnp.ndarray, log_std: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """Each row's noise ``z E``, ``E`` the row's exploration matrix drawn from ``key``: entries
    ``N(0, exp(log_std)**2)``, one matrix per row (env), the same for the same key."""
    n = latent.shape[0]
    matrices = jax.random.normal(key, (n, *log_std.shape)) * jnp.exp(log_std)
    return jnp.einsum("bi,bij->bj", latent, matrices)


class OrthoCritic(nn.Module):
    """The value MLP, started as SB3's PPO starts it where ``ortho_init`` is set."""

    net_arch: Sequence[int]
    activation_fn: Callable[[jnp.ndarray], jnp.ndarray] = nn.tanh
    ortho_init: bool = True
    features_extractor: Any = None
    features_dim: int = 512

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        x = Flatten()(x)
        for n in self.net_arch:
            x = self.activation_fn(nn.Dense(n, **_init(self.ortho_init, math.sqrt(2)))(x))
        return nn.Dense(1, **_init(self.ortho_init, 1.0))(x)


class GsdePPOPolicy(PPOPolicy):
    """SBX's PPO policy with SB3's gSDE (the module's docstring). The sbx backend trains a PPO
    config with ``use_sde: true`` with it."""

    def __init__(
        self,
        observation_space: Any,
        action_space: Any,
        lr_schedule: Any,
        net_arch: Any = None,
        ortho_init: bool = True,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("use_expln"):
            raise ValueError("use_expln: the gSDE port has SB3's default exp(log_std) only")
        kwargs.setdefault("actor_class", GsdeActor)
        kwargs.setdefault("critic_class", partial(OrthoCritic, ortho_init=ortho_init))
        super().__init__(
            observation_space, action_space, lr_schedule, net_arch, ortho_init, **kwargs
        )
        self.use_sde = True

    def build(self, key: jax.Array, lr_schedule: Any, max_grad_norm: float) -> jax.Array:
        key = super().build(key, lr_schedule, max_grad_norm)
        actor, vf = self.actor, self.vf
        # the modules' own apply (build put jitted ones on the instances), inside one jit
        actor_apply: Any = type(actor).apply
        vf_apply: Any = type(vf).apply

        def sample(actor_params: Any, obs: jnp.ndarray, key: jax.Array) -> Any:
            mean, latent, log_std = actor_apply(actor, actor_params, obs, method="parts")
            actions = mean + exploration_noise(latent, log_std, key)
            return actions, distribution(mean, latent, log_std).log_prob(actions)

        def predict_all(actor_params: Any, vf_params: Any, obs: jnp.ndarray, key: jax.Array) -> Any:
            actions, log_probs = sample(actor_params, obs, key)
            return actions, log_probs, vf_apply(vf, vf_params, obs).flatten()

        self._gsde_predict_all = jax.jit(predict_all)
        self._gsde_sample = jax.jit(sample)
        return key

    def predict_all(self, observation: np.ndarray, key: jax.Array) -> Any:
        return self._gsde_predict_all(
            self.actor_state.params, self.vf_state.params, observation, key
        )

    def _predict(self, observation: np.ndarray, deterministic: bool = False) -> Any:  # type: ignore[override]
        if deterministic:
            return PPOPolicy.select_action(self.actor_state, observation)
        return self._gsde_sample(self.actor_state.params, observation, self.noise_key)[0]

    def __getstate__(self) -> dict[str, Any]:  # the jitted closures are rebuilt by build
        state = self.__dict__.copy()
        state.pop("_gsde_predict_all", None)
        state.pop("_gsde_sample", None)
        return state


#: torch.nn.utils.clip_grad_norm_ adds this to the norm
CLIP_EPSILON = 1e-6


class JointClipPPO(PPO):
    """SBX's PPO with SB3's gradient clipping: one norm over the actor's and the critic's
    gradients (the module's docstring). Everything else is SBX's update: the same losses,
    the same per-minibatch advantage normalisation. Only training differs, so a saved model
    loads as SBX's PPO."""

    def _setup_model(self) -> None:
        super()._setup_model()
        if isinstance(self.policy, CnnPolicy):
            raise ValueError("JointClipPPO trains MLP policies (no CNN features extractor)")
        # (an instance attribute in place of SBX's static update, which train calls)
        self._one_update = partial(  # type: ignore[assignment]
            _joint_update, max_grad_norm=float(self.max_grad_norm)
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_one_update"]


@partial(jax.jit, static_argnames=["normalize_advantage", "share_features_extractor"])
def _joint_update(
    actor_state: Any,
    vf_state: Any,
    observations: np.ndarray,
    actions: np.ndarray,
    advantages: np.ndarray,
    returns: np.ndarray,
    old_log_prob: np.ndarray,
    clip_range: float,
    ent_coef: float,
    vf_coef: float,
    max_grad_norm: float,
    normalize_advantage: bool = True,
    share_features_extractor: bool = False,
) -> Any:
    """SBX's ``PPO._one_update`` (the same arguments and results) with the gradients of both
    networks scaled by SB3's clipping factor of their joint norm."""
    if normalize_advantage and len(advantages) > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

    def actor_loss(params: Any) -> Any:
        dist = actor_state.apply_fn(params, observations)
        ratio = jnp.exp(dist.log_prob(actions) - old_log_prob)
        clipped = jnp.clip(ratio, 1 - clip_range, 1 + clip_range)
        policy_loss = -jnp.minimum(advantages * ratio, advantages * clipped).mean()
        entropy_loss = -jnp.mean(dist.entropy())
        return policy_loss + ent_coef * entropy_loss, (ratio, policy_loss, entropy_loss)

    def critic_loss(params: Any) -> Any:
        values = vf_state.apply_fn(params, observations).flatten()
        return vf_coef * ((returns - values) ** 2).mean()

    (pg_loss, (ratio, policy_loss, entropy_loss)), actor_grads = jax.value_and_grad(
        actor_loss, has_aux=True
    )(actor_state.params)
    vf_loss, vf_grads = jax.value_and_grad(critic_loss)(vf_state.params)
    norm = optax.global_norm((actor_grads, vf_grads))
    scale = jnp.minimum(1.0, max_grad_norm / (norm + CLIP_EPSILON))
    actor_state = actor_state.apply_gradients(
        grads=jax.tree_util.tree_map(lambda g: g * scale, actor_grads)
    )
    vf_state = vf_state.apply_gradients(grads=jax.tree_util.tree_map(lambda g: g * scale, vf_grads))
    return (actor_state, vf_state), (pg_loss, policy_loss, entropy_loss, vf_loss, ratio)


def jax_compilation_cache(path: str | None = None) -> tuple[str, int]:
    """Turns on JAX's persistent compilation cache (a config's ``jax_cache``): XLA keeps each
    program it compiles in ``path`` (default: ``$JAX_COMPILATION_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/roller-racer/jax``, else ``~/.cache/roller-racer/jax``), however
    short its compile, and a later run of the same shapes on this machine loads it instead
    of compiling. Returns the folder and how many entries it held before."""
    if path is None:
        path = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if not path:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = os.path.join(base, "roller-racer", "jax")
    os.makedirs(path, exist_ok=True)
    entries = len(os.listdir(path))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    return path, entries


def _torch_drawn(params: Any, rng: np.random.Generator) -> Any:
    """``params`` (a flax parameter tree) with each dense layer's kernel and bias drawn
    uniform within +-1/sqrt(fan_in), fan_in the kernel's next-to-last axis (a vmapped
    critic's kernels have the critics first); the other leaves as they are."""

    def layer(path: tuple[Any, ...]) -> tuple[Any, ...]:
        return tuple(getattr(k, "key", k) for k in path[:-1])

    flat = jax.tree_util.tree_flatten_with_path(params)[0]
    fan_in = {layer(p): int(x.shape[-2]) for p, x in flat if getattr(p[-1], "key", 0) == "kernel"}

    def redraw(path: tuple[Any, ...], leaf: Any) -> Any:
        n = fan_in.get(layer(path))
        if getattr(path[-1], "key", None) not in ("kernel", "bias") or n is None:
            return leaf
        b = 1.0 / np.sqrt(n)
        return jnp.asarray(rng.uniform(-b, b, leaf.shape), dtype=leaf.dtype)

    return jax.tree_util.tree_map_with_path(redraw, params)


def torch_init(policy: Any, seed: int) -> None:
    """Redraws every dense layer of an SBX policy as PyTorch's ``nn.Linear`` draws it: the
    kernel and the bias uniform within +-1/sqrt(fan_in), from a NumPy stream of ``seed``.
    Each of the policy's flax train states (the actor's, the critics') gets the new
    parameters, and its target parameters, where it has them, the same, as SB3's
    targets start. Anything else in the parameters (CrossQ's BatchRenorm scales and
    offsets) is left as flax drew it. The containers keep their types, so the optimiser
    states built for them still fit."""
    rng = np.random.default_rng(seed)
    for name in sorted(vars(policy)):
        state = getattr(policy, name)
        if not isinstance(state, TrainState):
            continue
        params = _torch_drawn(state.params, rng)
        if hasattr(state, "target_params"):  # (JAX arrays are immutable: shared, not copied)
            state = state.replace(params=params, target_params=params)
        else:
            state = state.replace(params=params)
        setattr(policy, name, state)


class MirrorCrossQActor(CrossQActor):
    """SBX's CrossQ actor (``sbx.crossq.policies.Actor``: BatchRenorm on its input and after
    each hidden layer, then a squashed Gaussian) made equivariant under the mirror, as
    ``roller_racer.policies.MirrorCrossQPolicy``'s torch actor is: the network runs on the
    batch and its mirror image together, and the pre-squash mean is the odd part of its
    mean head, (m(x) - m(Mx)) / 2, the log-std the even part of its log-std head,
    (l(x) + l(Mx)) / 2, each head's output clipped as SBX clips it first. One batch of both
    keeps BatchRenorm's statistics the same for the two halves, so the symmetry is exact in
    training mode too.

    The layers are SBX's, in SBX's order; only the batch and the two heads' combination
    differ (SBX's ``Actor.__call__`` builds its distribution inside, so it is not called)."""

    sign: Sequence[float] = ()

    @nn.compact
    def __call__(self, x: jnp.ndarray, train: bool = False) -> Any:
        x = Flatten()(x)
        n = x.shape[0]
        x = jnp.concatenate([x, x * jnp.asarray(self.sign, dtype=x.dtype)], axis=0)

        def renorm() -> BatchRenorm:
            return BatchRenorm(
                use_running_average=not train,
                momentum=self.batch_norm_momentum,
                warmup_steps=self.renorm_warmup_steps,
            )

        if self.use_batch_norm:
            x = renorm()(x)
        else:  # SBX's dummy statistics, so that the parameter tree has batch_stats
            BatchRenorm(use_running_average=not train)(x)
        for n_units in self.net_arch:
            x = self.activation_fn(nn.Dense(n_units)(x))
            if self.use_batch_norm:
                x = renorm()(x)
        mean = nn.Dense(self.action_dim)(x)
        log_std = jnp.clip(nn.Dense(self.action_dim)(x), self.log_std_min, self.log_std_max)
        mean = 0.5 * (mean[:n] - mean[n:])
        log_std = 0.5 * (log_std[:n] + log_std[n:])
        return TanhTransformedDistribution(
            tfd.MultivariateNormalDiag(loc=mean, scale_diag=jnp.exp(log_std))
        )


class MirrorCrossQPolicy(CrossQPolicy):
    """SBX's ``CrossQPolicy`` with its actor equivariant under the Roller Racer's mirror,
    ``MirrorCrossQActor``: pi(M s) = -pi(s); the critics are CrossQ's own. It is the sbx
    backend's counterpart of ``roller_racer.policies.MirrorCrossQPolicy``: a config that
    names that policy trains with this one on the sbx backend. Its observations are the
    torch policy's (raw, or normalised by ``MirrorRunningMeanStd``'s statistics).

    :param obs_sign: the sign of each observation under the mirror (default as
        ``roller_racer.policies.MirrorActorCriticPolicy``'s)
    """

    mirrors_observations = True

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        *args: Any,
        obs_sign: Sequence[float] | None = None,
        **kwargs: Any,
    ):
        if "actor_class" in kwargs:
            raise ValueError("MirrorCrossQPolicy: its actor is MirrorCrossQActor (no actor_class)")
        self.obs_sign = checked_sign("MirrorCrossQPolicy", observation_space, obs_sign)
        kwargs["actor_class"] = partial(MirrorCrossQActor, sign=self.obs_sign)
        super().__init__(observation_space, action_space, *args, **kwargs)
