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

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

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
from roller_racer.goal_env import RollerRacerGoalEnv, RollerRacerGoalVectorEnv
from roller_racer.params import Limits, RacerParams
from roller_racer.steering import GoalStroke
from roller_racer.tasks import ENV_IDS, GOAL_ENV_IDS, register_all

__all__ = [
    "ENV_IDS",
    "GOAL_ENV_IDS",
    "BangBangFeedback",
    "GoalStroke",
    "Limits",
    "NSharpGait",
    "RacerParams",
    "RollerRacerEnv",
    "RollerRacerGoalEnv",
    "RollerRacerGoalVectorEnv",
    "RollerRacerVectorEnv",
    "SinusoidGait",
    "StrokeGait",
    "WaistedStrokeGait",
    "__version__",
    "dynamics",
]

register_all()

#: The lab's modules (``roller_racer.lab``), which were modules of the package itself: their
#: old names (``roller_racer.train``, ``roller_racer.zoo``, ...) still import, as the same
#: module objects under a DeprecationWarning, so that rl-zoo3 files (a callback named
#: ``roller_racer.train.SteadySpeedEval``, ``--gym-packages roller_racer.zoo``) and scripts
#: written before the move keep working.
MOVED_TO_LAB = frozenset(
    {
        "adaptive",
        "agents",
        "benchmark",
        "cli",
        "compare",
        "grid",
        "reproduce",
        "rllib",
        "robustness",
        "teacher",
        "throughput",
        "train",
        "tune",
        "zoo",
    }
)


class _MovedToLab(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves ``roller_racer.<name>`` of a moved module to ``roller_racer.lab.<name>``."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        head, _, name = fullname.rpartition(".")
        if head != __name__ or name not in MOVED_TO_LAB:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        new = f"{__name__}.lab.{spec.name.rpartition('.')[2]}"
        warnings.warn(
            f"{spec.name} is now {new}; the old name will go", DeprecationWarning, stacklevel=2
        )
        module = importlib.import_module(new)
        spec.loader_state = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # the module has run under its own name; the import machinery has just set the
        # alias's spec on it: put its own back
        assert module.__spec__ is not None
        module.__spec__ = module.__spec__.loader_state


sys.meta_path.append(_MovedToLab())
