"""SB3 policies for the goal task that see the goal from the vehicle (``RollerRacerGoal-v0``).

The goal env gives both goals in the episode's start frame, as HER needs: a relabelled
``desired_goal`` is a point the vehicle really reached (docs/tasks.md). A policy needs the
goal where the vehicle is and where it heads: the vector from P to the goal turned into
platform 1's frame. That is a rotation by the heading, a product of observations, which an
MLP on the raw Dict learns slowly if at all. ``GoalFrameExtractor`` computes it in the
network, from the Dict the policy is given, so it holds for relabelled goals as well: the
observation's six values (each scaled by its bound, or by ``rate_scale`` where it has
none), the unit vector to the goal in platform 1's frame (observations 4-5 are the sine
and cosine of the heading turned since the reset), and the distance over
``distance_scale``.

In a config or an rl-zoo3 file: ``policy: roller_racer.goal_policies.GoalActorCriticPolicy``
(PPO, A2C), ``GoalSACPolicy`` (SAC) or ``GoalTQCPolicy`` (TQC, with sb3-contrib). The Dict
observation is then not normalised (``normalize: {norm_obs: false}``): the rotation needs
the sine and cosine as they are.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import MultiInputPolicy as SACMultiInputPolicy

#: the observation rows of the heading turned since the reset: sin, cos
_SIN, _COS = 4, 5


class GoalFrameExtractor(BaseFeaturesExtractor):
    """The goal env's Dict observation as the vehicle sees it: the observation (scaled),
    the unit vector from P to ``desired_goal`` in platform 1's frame, and its length over
    ``distance_scale`` (m)."""

    scale: th.Tensor  # (a buffer: saved with the weights, moved with the module)

    def __init__(
        self,
        observation_space: spaces.Dict,
        distance_scale: float = 10.0,
        rate_scale: float = 0.5,
    ) -> None:
        box = observation_space["observation"]
        if not isinstance(box, spaces.Box) or box.shape is None or box.shape[0] < 6:
            raise ValueError(
                f"GoalFrameExtractor needs the goal env's 'observation' of at least 6 "
                f"values, got {box}"
            )
        if not distance_scale > 0 or not rate_scale > 0:
            raise ValueError(
                f"distance_scale and rate_scale must be > 0, got {distance_scale}, {rate_scale}"
            )
        n = int(box.shape[0])
        super().__init__(observation_space, features_dim=n + 3)
        high = np.asarray(box.high, dtype=np.float64)
        scale = np.where(
            np.isfinite(high) & (high > 0), 1.0 / np.where(high > 0, high, 1), rate_scale
        )
        self.register_buffer("scale", th.as_tensor(scale, dtype=th.float32))
        self.distance_scale = float(distance_scale)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:  # type: ignore[override]
        o = observations["observation"]
        r = observations["desired_goal"] - observations["achieved_goal"]
        s, c = o[:, _SIN], o[:, _COS]
        bx = c * r[:, 0] + s * r[:, 1]  # the goal in platform 1's frame
        by = c * r[:, 1] - s * r[:, 0]
        d = th.sqrt(bx * bx + by * by).clamp_min(1e-6)
        return th.cat(
            [
                o * self.scale,
                (bx / d)[:, None],
                (by / d)[:, None],
                (d / self.distance_scale)[:, None],
            ],
            dim=1,
        )


def _with_extractor(kwargs: dict[str, Any]) -> dict[str, Any]:
    kwargs.setdefault("features_extractor_class", GoalFrameExtractor)
    return kwargs


class GoalActorCriticPolicy(MultiInputActorCriticPolicy):
    """SB3's ``MultiInputPolicy`` for PPO and A2C with ``GoalFrameExtractor``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **_with_extractor(kwargs))


class GoalSACPolicy(SACMultiInputPolicy):
    """SB3's ``MultiInputPolicy`` for SAC with ``GoalFrameExtractor``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **_with_extractor(kwargs))


def __getattr__(name: str) -> Any:
    """``GoalTQCPolicy``: TQC's ``MultiInputPolicy`` with ``GoalFrameExtractor`` (needs
    sb3-contrib, imported when asked for)."""
    if name == "GoalTQCPolicy":
        from sb3_contrib.tqc.policies import MultiInputPolicy as TQCMultiInputPolicy

        class GoalTQCPolicy(TQCMultiInputPolicy):
            """TQC's ``MultiInputPolicy`` with ``GoalFrameExtractor``."""

            def __init__(self, *args: Any, **kwargs: Any) -> None:
                super().__init__(*args, **_with_extractor(kwargs))

        GoalTQCPolicy.__module__, GoalTQCPolicy.__qualname__ = __name__, name
        globals()[name] = GoalTQCPolicy
        return GoalTQCPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
