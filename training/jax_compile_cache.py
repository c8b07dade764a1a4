"""What JAX's compilation cache saves a PPO run on the sbx backend: the default config's
model (gSDE, 32 envs, 256-step rollouts) is built and trained for four rollouts of 8192
steps, in a fresh process with a fresh cache folder (cold), then in another process with
the folder the first one filled (warm). Prints the seconds of each phase as a table, and
with ``--report`` writes it into docs/performance.md's ``jax-cache`` section.

    python training/jax_compile_cache.py [--report]

Needs the ``sbx`` extra.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROLLOUTS = 4
PAGE = Path(__file__).resolve().parent.parent / "docs" / "performance.md"


def one_process() -> dict[str, object]:
    warnings.filterwarnings("ignore")
    from sbx import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from roller_racer.jax_policies import GsdePPOPolicy, jax_compilation_cache
    from roller_racer.sb3 import RollerRacerVecEnv

    _, entries = jax_compilation_cache(os.environ["CACHE"])
    t0 = time.perf_counter()
    venv = VecNormalize(RollerRacerVecEnv(32, action_mode="velocity", max_episode_steps=5000))
    model = PPO(
        GsdePPOPolicy,
        venv,
        n_steps=256,
        batch_size=256,
        n_epochs=10,
        gamma=0.999,
        gae_lambda=0.98,
        use_sde=True,
        seed=0,
        policy_kwargs={"net_arch": [64, 64]},
    )
    build = time.perf_counter() - t0
    rounds = []
    for _ in range(ROLLOUTS):
        t = time.perf_counter()
        model.learn(8192, reset_num_timesteps=False)
        rounds.append(time.perf_counter() - t)
    return {"entries": entries, "build": build, "rounds": rounds}


def main() -> None:
    if os.environ.get("CACHE"):
        print(json.dumps(one_process()))
        return
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--report", action="store_true", help=f"fill {PAGE.name}'s jax-cache section")
    args = p.parse_args()
    cols = ["cache", "entries at start", "model built (s)", "first rollout and update (s)"]
    rows = ["| " + " | ".join([*cols, "later ones, each (s)", "machine"]) + " |"]
    rows.append("|---|---:|---:|---:|---:|---|")
    from roller_racer.lab.grid import machine

    m = machine()
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, CACHE=cache)
        for name in ("cold", "warm"):
            out = subprocess.run(
                [sys.executable, __file__], env=env, capture_output=True, text=True, check=True
            )
            r = json.loads(out.stdout.strip().splitlines()[-1])
            later = sum(r["rounds"][1:]) / (ROLLOUTS - 1)
            first = r["rounds"][0]
            rows.append(
                f"| {name} | {r['entries']} | {r['build']:.2f} | {first:.2f} | {later:.2f} "
                f"| {m['cpu']}, {m['cores']} cores |"
            )
    print("\n".join(rows))
    if args.report:
        from roller_racer.sections import fill_page

        fill_page(PAGE, {"jax-cache": "\n".join(rows)})
        print(f"wrote {PAGE}")


if __name__ == "__main__":
    main()
