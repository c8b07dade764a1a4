"""RollerRacer-v0 with normalised rewards, for RLlib's env runners (issue #30).

SB3's ``VecNormalize`` divides each reward by the running standard deviation of the
discounted return; RLlib has no such step. Gymnasium's vector ``NormalizeReward`` does the
same on the native vector env. Importing this module registers
``RollerRacerNormalizedReward-v0``, so the id ``roller_racer.lab.rllib_env:...`` makes
Gymnasium import it in every env runner, as ``roller_racer:RollerRacer-v0`` does the package.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.wrappers.vector import NormalizeReward

from roller_racer.env import RollerRacerVectorEnv
from roller_racer.tasks import TASKS

ID = "RollerRacerNormalizedReward-v0"
#: the discount of the normalising return: the shipped config's gamma
GAMMA = 0.999


def normalized_vector_env(
    num_envs: int, gamma: float = GAMMA, **kwargs: Any
) -> gym.vector.VectorEnv:
    """The native vector env of RollerRacer-v0's keywords with ``kwargs``, its rewards
    normalised by Gymnasium's ``NormalizeReward`` (discount ``gamma``)."""
    return NormalizeReward(RollerRacerVectorEnv(num_envs, **kwargs), gamma=gamma)


if ID not in gym.registry:
    gym.register(
        id=ID,
        entry_point="roller_racer.env:RollerRacerEnv",
        vector_entry_point="roller_racer.lab.rllib_env:normalized_vector_env",
        max_episode_steps=TASKS["RollerRacer-v0"].max_episode_steps,
    )
