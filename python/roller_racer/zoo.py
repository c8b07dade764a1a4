"""rl-zoo3 on the native VecEnv, opt-in: ``--gym-packages roller_racer.zoo``.

    python -m rl_zoo3.train --algo ppo --env RollerRacer-v0 --gym-packages roller_racer.zoo \\
        --conf-file training/hyperparams/ppo.yml

The zoo builds its envs with SB3's ``make_vec_env``: a list of factories of single envs,
each wrapped in a Monitor, handed to a DummyVecEnv. Importing this module sets the zoo's own
hook for another VecEnv (``ExperimentManager.default_vec_env_cls``, which ``enjoy`` reads
too) to ``native_vec_env``: for RollerRacer-v0 it builds the first env only to read its
keywords, time limit and Monitor settings, and returns one ``RollerRacerVecEnv`` of all the
envs under a ``VecMonitor`` that writes the same monitor file (``<log>/0.monitor.csv``, the
zoo's ``r, l, t`` columns and ``info_keywords``). ``make_vec_env`` then seeds it as it seeds
a DummyVecEnv (env i with seed + i), and the envs start from the same states as the single
envs would. Any other env id gets the zoo's DummyVecEnv unchanged.

Without this module (``--gym-packages roller_racer``) the zoo trains on its DummyVecEnv of
single envs: the same trajectories, stepped one env at a time.

``python -m roller_racer.zoo record_video --algo ppo --env RollerRacer-v0 -f training/agents``
runs a zoo script with the env registered (``record_video`` has no ``--gym-packages``).
"""

from __future__ import annotations

import runpy
import sys
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from roller_racer.env import RollerRacerEnv
from roller_racer.sb3 import RollerRacerVecEnv

# the wrappers gym.make and make_vec_env put around an env; any other one (the zoo's
# env_wrapper) cannot be applied to the envs of one native VecEnv
_KNOWN = (Monitor, TimeLimit, OrderEnforcing, PassiveEnvChecker)


def native_vec_env(env_fns: Sequence[Callable[[], gym.Env]], **vec_env_kwargs: Any) -> VecEnv:
    """A VecEnv of the envs ``env_fns`` make: one ``RollerRacerVecEnv`` under a VecMonitor
    where they are RollerRacer envs, else the DummyVecEnv the zoo would have built."""
    first = env_fns[0]()
    env: Any = first
    monitor: Monitor | None = None
    max_episode_steps: int | None = None
    while isinstance(env, gym.Wrapper):
        if isinstance(env, Monitor):
            monitor = env
        elif isinstance(env, TimeLimit):
            max_episode_steps = env._max_episode_steps
        elif not isinstance(env, _KNOWN):
            if isinstance(env.unwrapped, RollerRacerEnv):
                raise ValueError(
                    f"roller_racer.zoo: the native VecEnv cannot apply the per-env wrapper "
                    f"{type(env).__name__} (the zoo's env_wrapper); use --gym-packages "
                    "roller_racer for the zoo's DummyVecEnv"
                )
            break
        env = env.env
    if not isinstance(env, RollerRacerEnv):
        return DummyVecEnv([lambda: first, *env_fns[1:]], **vec_env_kwargs)
    if vec_env_kwargs:
        raise ValueError(f"roller_racer.zoo: unexpected vec_env_kwargs {sorted(vec_env_kwargs)}")
    kwargs: dict[str, Any] = dict(env._init_kwargs)
    filename = info_keywords = None
    if monitor is not None:
        info_keywords = monitor.info_keywords
        writer = monitor.results_writer
        if writer is not None:
            filename = writer.file_handler.name
    first.close()  # closes its monitor file: the VecMonitor writes it anew
    venv = RollerRacerVecEnv(
        len(env_fns),
        max_episode_steps=max_episode_steps,
        render_mode=kwargs.pop("render_mode"),
        **kwargs,
    )
    return VecMonitor(venv, filename=filename, info_keywords=info_keywords or ())


# a staticmethod: the zoo reads the hook from instances too
ExperimentManager.default_vec_env_cls = staticmethod(native_vec_env)  # type: ignore[assignment]


#: The zoo's scripts that ``python -m roller_racer.zoo <script>`` runs.
SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def main(argv: list[str] | None = None) -> None:
    """``python -m roller_racer.zoo <script> [its flags]``: one of the zoo's scripts with
    RollerRacer-v0 registered and the native VecEnv hook set. ``record_video`` has no
    ``--gym-packages`` flag (and takes no ``module:id`` env), so this is how it finds the env.
    """
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in SCRIPTS:
        sys.exit(f"usage: python -m roller_racer.zoo {{{','.join(SCRIPTS)}}} [flags of the script]")
    sys.argv = [f"rl_zoo3.{argv[0]}", *argv[1:]]
    runpy.run_module(f"rl_zoo3.{argv[0]}", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
