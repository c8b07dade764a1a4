"""What a scored env's construction and a randomised vehicle's reset cost, the first time (the
kernel searches the vehicle's bound) and again (the kernel's kept optimum), side by side in
one process: `python experiments/bound-memo/measure.py` (figures to stdout)."""

from __future__ import annotations

import time

import gymnasium as gym

import roller_racer  # noqa: F401 (registers the tasks)
from roller_racer import RollerRacerVectorEnv
from roller_racer.lab.grid import machine


def seconds(make) -> float:
    t0 = time.perf_counter()
    make()
    return time.perf_counter() - t0


def main() -> None:
    m = machine()
    print(f"{m['cpu']} ({m.get('cpu_id', '')}), {m['cores']} cores")
    print("| what | first (searched) s | again (kept) s |")
    print("|---|---:|---:|")
    for task in ("RollerRacer-v1", "RollerRacerPrototype-v1"):
        first = seconds(lambda t=task: gym.make(t).reset(seed=0))
        again = seconds(lambda t=task: gym.make(t).reset(seed=0))
        print(f"| gym.make({task!r}) and one reset | {first:.4f} | {again:.4f} |")
    env = RollerRacerVectorEnv(
        32, domain_randomization=0.1, score_from=200.0, min_bound=0.1, bound_gait="waisted"
    )
    first = seconds(lambda: env.reset(seed=0))
    again = seconds(lambda: env.reset(seed=0))
    print(f"| 32 randomised vehicles' resets (RollerRacerRandom-v1) | {first:.4f} | {again:.4f} |")


if __name__ == "__main__":
    main()
