"""rl-zoo3 on the native VecEnv, opt-in: ``--gym-packages roller_racer.lab.zoo``.

    python -m rl_zoo3.train --algo ppo --env RollerRacer-v0 --gym-packages roller_racer.lab.zoo \\
        --conf-file training/hyperparams/ppo.yml

The zoo builds its envs with SB3's ``make_vec_env``: a list of factories of single envs,
each wrapped in a Monitor, handed to a DummyVecEnv. Importing this module sets the zoo's own
hook for another VecEnv (``ExperimentManager.default_vec_env_cls``, which ``enjoy`` reads
too) to ``roller_racer.sb3.native_vec_env``: for the RollerRacer tasks (``roller_racer.tasks``)
it builds the first env only to read its keywords, time limit and Monitor settings, and
returns one ``RollerRacerVecEnv`` of the task with all the envs under a ``VecMonitor`` that
writes the same monitor file (``<log>/0.monitor.csv``, the zoo's ``r, l, t`` columns and
``info_keywords``).
``make_vec_env`` then seeds it as it seeds a DummyVecEnv (env i with seed + i), and the envs
start from the same states as the single envs would. Any other env id gets the zoo's
DummyVecEnv unchanged.

Without this module (``--gym-packages roller_racer``) the zoo trains on its DummyVecEnv of
single envs: the same trajectories, stepped one env at a time. This module also names
``roller_racer.her.NStepHerReplayBuffer`` where the zoo reads a file's
``replay_buffer_class``, as SB3's ``HerReplayBuffer`` is named there.

``python -m roller_racer.lab.zoo record_video --algo ppo --env RollerRacer-v0 -f training/agents``
runs a zoo script with the env registered (``record_video`` has no ``--gym-packages``).
"""

from __future__ import annotations

import runpy
import sys
import warnings

import rl_zoo3.exp_manager
from rl_zoo3.exp_manager import ExperimentManager

from roller_racer.her import NStepHerReplayBuffer
from roller_racer.sb3 import NSTEP_LOAD_WARNING, native_vec_env

# a staticmethod: the zoo reads the hook from instances too
ExperimentManager.default_vec_env_cls = staticmethod(native_vec_env)  # type: ignore[assignment]
# the zoo evaluates a file's replay_buffer_class in its own module: HER with n-step returns
# by its name there, as HerReplayBuffer is
rl_zoo3.exp_manager.NStepHerReplayBuffer = NStepHerReplayBuffer  # type: ignore[attr-defined]
# the zoo's enjoy loads the committed SAC, TD3 and TQC agents (n-step returns) with SB3's own
# load, which would warn of nothing the user did (roller_racer.sb3.NSTEP_LOAD_WARNING)
warnings.filterwarnings("ignore", message=NSTEP_LOAD_WARNING)


#: The zoo's scripts that ``python -m roller_racer.lab.zoo <script>`` runs.
SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def main(argv: list[str] | None = None) -> None:
    """``python -m roller_racer.lab.zoo <script> [its flags]``: one of the zoo's scripts with
    RollerRacer-v0 registered and the native VecEnv hook set. ``record_video`` has no
    ``--gym-packages`` flag (and takes no ``module:id`` env), so this is how it finds the env.
    """
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in SCRIPTS:
        sys.exit(
            f"usage: python -m roller_racer.lab.zoo {{{','.join(SCRIPTS)}}} [flags of the script]"
        )
    sys.argv = [f"rl_zoo3.{argv[0]}", *argv[1:]]
    runpy.run_module(f"rl_zoo3.{argv[0]}", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
