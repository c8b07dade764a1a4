"""SBX's SAC updates per second, with XLA's CPU runtime on one thread or on its default.

Builds the package's SAC config on SBX (the native VecEnv, 4 envs), fills the replay buffer
with 20k steps, then times 5 x 20 calls of ``train(32, 256)`` (the config's round of 32
gradient steps of 256 transitions) and prints the gradient steps per second. XLA reads its
flags when JAX starts, so each setting is a process of its own:

    python training/xla_threads.py                                   # XLA's default
    XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" \\
        python training/xla_threads.py                               # one thread

Run two at once (``&``) for the figures of two runs sharing the machine, as the
benchmark's runs do (docs/performance.md).
"""

from __future__ import annotations

import json
import os
import time

import numpy as np


def main() -> None:
    import sbx
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from roller_racer.sb3 import RollerRacerVecEnv

    venv = VecNormalize(
        VecMonitor(RollerRacerVecEnv(4, seed=0, max_episode_steps=5000)),
        norm_reward=False,
        gamma=0.999,
    )
    model = sbx.SAC(
        "MlpPolicy",
        venv,
        n_steps=16,
        gamma=0.999,
        train_freq=64,
        gradient_steps=32,
        learning_starts=100_000,  # (no updates while the buffer fills)
        batch_size=256,
        buffer_size=300_000,
        tau=0.01,
        policy_kwargs={"net_arch": [128, 128]},
        seed=0,
    )
    model.learn(20_000)
    for _ in range(3):  # the first call compiles
        model.train(32, 256)
    rates = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(20):
            model.train(32, 256)
        rates.append(20 * 32 / (time.perf_counter() - t))
    out = {
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "gradient_steps_per_second": [round(r) for r in rates],
        "median": round(float(np.median(rates))),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
