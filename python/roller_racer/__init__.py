"""roller-racer: the Roller Racer as a native, vectorised Gymnasium environment.

``import roller_racer`` registers the tasks (``roller_racer.tasks``): ``RollerRacer-v0``, the
nominal vehicle; ``RollerRacer-v1``, the same scored over 100 s episodes; and
``RollerRacerRandom-v0``, a vehicle drawn within +-10% of Table II at each reset::

    import gymnasium as gym
    import roller_racer

    env = gym.make("RollerRacer-v0")
    envs = gym.make_vec("RollerRacer-v0", num_envs=64, vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from roller_racer import dynamics
from roller_racer._core import __version__
from roller_racer.env import RollerRacerEnv, RollerRacerVectorEnv
from roller_racer.gaits import (
    BangBangFeedback,
    NSharpGait,
    SinusoidGait,
    StrokeGait,
    WaistedStrokeGait,
)
from roller_racer.params import Limits, RacerParams
from roller_racer.tasks import ENV_IDS, register_all

__all__ = [
    "ENV_IDS",
    "BangBangFeedback",
    "Limits",
    "NSharpGait",
    "RacerParams",
    "RollerRacerEnv",
    "RollerRacerVectorEnv",
    "SinusoidGait",
    "StrokeGait",
    "WaistedStrokeGait",
    "__version__",
    "dynamics",
]

register_all()
