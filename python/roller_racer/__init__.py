"""roller-racer: the Roller Racer as a native, vectorised Gymnasium environment.

``import roller_racer`` registers ``RollerRacer-v0``::

    import gymnasium as gym
    import roller_racer

    env = gym.make("RollerRacer-v0")
    envs = gym.make_vec("RollerRacer-v0", num_envs=64, vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from roller_racer import dynamics
from roller_racer._core import __version__
from roller_racer.env import RollerRacerEnv, RollerRacerVectorEnv
from roller_racer.gaits import BangBangFeedback, NSharpGait, SinusoidGait, StrokeGait
from roller_racer.params import Limits, RacerParams

__all__ = [
    "BangBangFeedback",
    "Limits",
    "NSharpGait",
    "RacerParams",
    "RollerRacerEnv",
    "RollerRacerVectorEnv",
    "SinusoidGait",
    "StrokeGait",
    "__version__",
    "dynamics",
]

if "RollerRacer-v0" not in registry:
    register(
        id="RollerRacer-v0",
        entry_point="roller_racer.env:RollerRacerEnv",
        vector_entry_point="roller_racer.env:RollerRacerVectorEnv",
        max_episode_steps=1000,
    )
