"""Mirror-equivariant policies: an actor-critic for SB3's on-policy algorithms (A2C, PPO),
and CrossQ's policy with an equivariant actor (``MirrorCrossQPolicy``, with sb3-contrib).

The Roller Racer is symmetric under the mirror through its reward axis: phi, phid, omega
and sin(psi - axis) change sign, v1 and cos(psi - axis) do not, the hinge command changes
sign, and the reward (the speed along the axis) is unchanged. A gait and its mirror image
earn the same, so an optimal policy can be taken equivariant: pi(M s) = -pi(s). An
unconstrained policy need not be, and one that drives the stroke a little lopsided (a mean
hinge angle off zero) drives in a circle, which the env's 1 s reward axis pays almost as
much as a straight line (docs/benchmark.md, "A2C circles").

``MirrorActorCriticPolicy`` makes the symmetry exact: the action's mean is a bias-free
linear function of the odd part of the actor MLP, (f(x) - f(Mx)) / 2, so it changes sign
with the mirror; gSDE's noise is a linear function of both parts, and its distribution is
symmetric about 0; the critic is the even part of its MLP. The policy has no lopsided
default: its action is 0 where the state is its own mirror image. It can still break the
symmetry spontaneously (a gait whose mirror image is another gait), so it does not rule
circles out.

The mirror must be a mirror of what the network sees. VecNormalize's running mean and
variance of the observations alone have offsets that are not symmetric; ``roller-racer
train`` gives a mirror policy ``MirrorRunningMeanStd`` instead, the statistics of the
observations and their mirror images, with which the normalisation commutes with the
mirror. Raw observations (``normalize: {norm_obs: false, ...}``, with a fixed scale,
``obs_scale``, if wanted) need nothing.

In a config or an rl-zoo3 file: ``policy: roller_racer.policies.MirrorActorCriticPolicy``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import (
    DiagGaussianDistribution,
    Distribution,
    StateDependentNoiseDistribution,
)
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import MlpExtractor
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

# the signs of the 6 observations under the mirror: phi, phid, v1, omega, sin, cos
MIRROR_SIGN = (-1.0, -1.0, 1.0, -1.0, -1.0, 1.0)


def default_sign(n: int) -> tuple[float, ...]:
    """The mirror's signs for an observation of ``n`` values: the 6 of RollerRacer-v0, 8
    with its phase clock (time does not change with the mirror), or k stacked frames of
    either."""
    fits = [
        sign * (n // len(sign))
        for sign in (MIRROR_SIGN, MIRROR_SIGN + (1.0, 1.0))
        if n % len(sign) == 0
    ]
    if len(fits) != 1:
        raise ValueError(
            f"no default mirror for an observation of {n} values (RollerRacer-v0 has 6, 8 "
            "with phase_clock, or k stacked frames of either): give obs_sign"
        )
    return fits[0]


def checked_sign(
    policy: str, observation_space: spaces.Space, obs_sign: Sequence[float] | None
) -> tuple[float, ...]:
    """The mirror's signs for ``policy``'s observations (``default_sign`` when None), or a
    ValueError naming what is wrong."""
    if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
        raise ValueError(f"{policy} needs a flat Box observation, got {observation_space}")
    n = observation_space.shape[0]
    sign = np.asarray(default_sign(n) if obs_sign is None else obs_sign, np.float64)
    if sign.shape != (n,) or not np.all(np.abs(sign) == 1.0):
        raise ValueError(f"obs_sign must be {n} values of +1 or -1, got {obs_sign!r}")
    return tuple(float(v) for v in sign)


class MirrorRunningMeanStd(RunningMeanStd):
    """SB3's running mean and variance (VecNormalize's ``obs_rms``) of the observations
    together with their mirror images: the odd observations' mean is then exactly 0 and
    each variance the same for both, so that VecNormalize's normalisation (and its clip)
    commutes with the mirror, normalize(M s) = M normalize(s), and a mirror-equivariant
    policy stays equivariant on normalised observations.

    A batch's moments are those of the batch and its mirror image (for an odd observation:
    mean 0, variance mean(x^2)); ``update``, ``combine`` and ``copy`` keep them so."""

    def __init__(self, sign: Sequence[float], epsilon: float = 1e-4):
        super().__init__(epsilon, shape=(len(sign),))
        self.odd = np.asarray(sign, np.float64) < 0

    def update_from_moments(
        self, batch_mean: np.ndarray, batch_var: np.ndarray, batch_count: float
    ) -> None:
        batch_mean = np.array(batch_mean, np.float64)
        batch_var = np.array(batch_var, np.float64)
        batch_var[self.odd] += np.square(batch_mean[self.odd])
        batch_mean[self.odd] = 0.0
        super().update_from_moments(batch_mean, batch_var, batch_count)

    def copy(self) -> MirrorRunningMeanStd:
        new = MirrorRunningMeanStd([-1.0 if odd else 1.0 for odd in self.odd])
        new.mean, new.var, new.count = self.mean.copy(), self.var.copy(), float(self.count)
        return new


class MirrorMlpExtractor(nn.Module):
    """Wraps SB3's ``MlpExtractor``: scales the features; the actor's latent is the odd part
    of the actor MLP f under ``features -> sign * features`` beside its even part,
    [(f(x) - f(Mx)) / 2, (f(x) + f(Mx)) / 2]; the critic's latent is the even part of the
    critic MLP."""

    sign: th.Tensor
    inv_scale: th.Tensor

    def __init__(self, inner: MlpExtractor, sign: Sequence[float], scale: Sequence[float]):
        super().__init__()
        self.inner = inner
        self.latent_dim_pi = 2 * inner.latent_dim_pi
        self.latent_dim_vf = inner.latent_dim_vf
        self.register_buffer("sign", th.as_tensor(np.asarray(sign, np.float32)))
        self.register_buffer("inv_scale", th.as_tensor(1.0 / np.asarray(scale, np.float32)))

    def forward(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        x = features * self.inv_scale
        f, f_mirror = self.inner.forward_actor(x), self.inner.forward_actor(x * self.sign)
        return th.cat([0.5 * (f - f_mirror), 0.5 * (f + f_mirror)], dim=-1)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        x = features * self.inv_scale
        return 0.5 * (self.inner.forward_critic(x) + self.inner.forward_critic(x * self.sign))


class MirrorActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` (an MLP actor and critic) made equivariant under the
    Roller Racer's mirror: pi(M s) = -pi(s) for the action's distribution, V(M s) = V(s).

    :param obs_sign: the sign of each observation under the mirror (default: the env's
        6 observations, 8 with its phase clock, or stacked frames of either)
    :param obs_scale: a fixed positive scale of each observation; the network sees
        obs / obs_scale (default: 1, the raw observations, with which A2C learned the
        stroke within 175k steps in two runs, and did not in 600k with phi / 0.8,
        phid / 10, v1 / 3 and omega / 10)

    The other arguments are ``ActorCriticPolicy``'s. The action space must be a Box whose
    mirror is its negation (RollerRacer-v0's hinge command).
    """

    #: it mirrors what it is given: VecNormalize's statistics must be MirrorRunningMeanStd
    mirrors_observations = True

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        *args: Any,
        obs_sign: Sequence[float] | None = None,
        obs_scale: Sequence[float] | None = None,
        **kwargs: Any,
    ):
        self.obs_sign = checked_sign("MirrorActorCriticPolicy", observation_space, obs_sign)
        if not isinstance(action_space, spaces.Box) or not np.allclose(
            action_space.low, -action_space.high
        ):
            raise ValueError(
                f"MirrorActorCriticPolicy needs a Box action symmetric about 0, got {action_space}"
            )
        n = len(self.obs_sign)
        scale = np.asarray((1.0,) * n if obs_scale is None else obs_scale, np.float64)
        if scale.shape != (n,) or not np.all(np.isfinite(scale) & (scale > 0)):
            raise ValueError(f"obs_scale must be {n} finite values > 0, got {obs_scale!r}")
        self.obs_scale = tuple(float(v) for v in scale)
        super().__init__(observation_space, action_space, *args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        super()._build_mlp_extractor()
        mirrored = MirrorMlpExtractor(self.mlp_extractor, self.obs_sign, self.obs_scale)
        self.mlp_extractor = mirrored  # type: ignore[assignment]  # the same interface

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        """The mean from the odd half of the latent alone (the head's weights on the even
        half are not used); gSDE's noise, theta . latent, from both halves. Its variance,
        sum of latent_j^2 sigma_j^2, is then even and its mean 0, so the action's
        distribution at M x is the negation of that at x. An odd latent alone would starve
        the exploration where the state is nearly symmetric (at rest, where every run
        starts); an even one alone cannot explore an odd stroke (on scaled inputs neither
        moved in 600k steps of A2C; docs/benchmark.md)."""
        odd = latent_pi[..., : latent_pi.shape[-1] // 2]
        weight = cast(nn.Linear, self.action_net).weight[:, : odd.shape[-1]]
        mean_actions = nn.functional.linear(odd, weight)
        if isinstance(self.action_dist, DiagGaussianDistribution):
            return self.action_dist.proba_distribution(mean_actions, self.log_std)
        if isinstance(self.action_dist, StateDependentNoiseDistribution):
            return self.action_dist.proba_distribution(mean_actions, self.log_std, latent_pi)
        raise ValueError(f"MirrorActorCriticPolicy: unsupported distribution {self.action_dist}")

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(obs_sign=self.obs_sign, obs_scale=self.obs_scale)
        return data


class _MirrorActorMixin:
    """For the actors of SAC's family (a squashed Gaussian from ``get_action_dist_params``):
    the pre-squash mean is made odd and the log-std even under the mirror, by running the
    actor on the batch and its mirror image together, (m(x) - m(Mx)) / 2 and
    (l(x) + l(Mx)) / 2. One batch of both keeps batch normalisation (CrossQ's BatchRenorm)
    the same for the two halves, so the symmetry is exact in training mode too."""

    sign: th.Tensor

    def get_action_dist_params(
        self, obs: PyTorchObs
    ) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        assert isinstance(obs, th.Tensor)  # a flat Box observation
        n = obs.shape[0]
        both = th.cat([obs, obs * self.sign])
        mean, log_std, kwargs = super().get_action_dist_params(both)  # type: ignore[misc]
        if kwargs:
            raise ValueError("the mirror actor does not take gSDE (use_sde: false)")
        return 0.5 * (mean[:n] - mean[n:]), 0.5 * (log_std[:n] + log_std[n:]), kwargs


try:
    from sb3_contrib.crossq.policies import Actor as _CrossQActor
    from sb3_contrib.crossq.policies import CrossQPolicy as _CrossQPolicy
except ImportError:  # sb3-contrib is the benchmark extra
    _HAVE_CONTRIB = False
else:
    _HAVE_CONTRIB = True

    class MirrorCrossQActor(_MirrorActorMixin, _CrossQActor):
        """CrossQ's actor, equivariant under the mirror (``_MirrorActorMixin``)."""

        def __init__(self, *args: Any, obs_sign: Sequence[float], **kwargs: Any):
            super().__init__(*args, **kwargs)
            self.register_buffer("sign", th.as_tensor(np.asarray(obs_sign, np.float32)))

    class MirrorCrossQPolicy(_CrossQPolicy):  # type: ignore[misc, valid-type]
        """sb3-contrib's ``CrossQPolicy`` with its actor equivariant under the Roller
        Racer's mirror: pi(M s) = -pi(s) (the critic is CrossQ's own). Its observations
        are normalised as ``MirrorActorCriticPolicy``'s (raw, or by
        ``MirrorRunningMeanStd``'s statistics).

        :param obs_sign: the sign of each observation under the mirror (default as
            ``MirrorActorCriticPolicy``'s)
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
            self.obs_sign = checked_sign("MirrorCrossQPolicy", observation_space, obs_sign)
            super().__init__(observation_space, action_space, *args, **kwargs)

        def make_actor(self, features_extractor: Any = None) -> MirrorCrossQActor:
            kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
            return MirrorCrossQActor(**kwargs, obs_sign=self.obs_sign).to(self.device)

        def _get_constructor_parameters(self) -> dict[str, Any]:
            data = super()._get_constructor_parameters()
            data.update(obs_sign=self.obs_sign)
            return data


def __getattr__(name: str) -> Any:
    if name in ("MirrorCrossQPolicy", "MirrorCrossQActor") and not _HAVE_CONTRIB:
        raise AttributeError(f"{name} needs sb3-contrib (the benchmark extra)")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
