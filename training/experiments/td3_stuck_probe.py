"""What the stuck TD3 runs' actors do (issue #31, docs/benchmark-backends.md).

Loads the 50k-step checkpoints of the benchmark's ``td3-sbx-torchinit`` runs (as
``roller-racer benchmark --algos td3-sbx-torchinit --seeds 0-9 --runs-dir
runs/benchmark/backends`` leaves them) and prints, for each stuck seed, the deterministic
actions on two sets of states: the vehicle's own from rest, and a moving vehicle's (seed
0's gait, steps 500-999), with the share of normalised inputs that VecNormalize clips.

    python training/experiments/td3_stuck_probe.py
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import roller_racer  # noqa: F401  (registers the env)


@dataclass
class Args:
    runs: Path = Path("runs/benchmark/backends/td3-sbx-torchinit")
    good_seed: int = 0
    stuck_seeds: list[int] = field(default_factory=lambda: [4, 8, 9])
    steps: int = 50_000


def load(args: Args, seed: int) -> tuple[Any, Any]:
    from sbx import TD3

    d = args.runs / f"seed_{seed}" / "checkpoints"
    model = TD3.load(d / f"td3_{args.steps}_steps.zip", device="cpu")
    with open(d / f"td3_vecnormalize_{args.steps}_steps.pkl", "rb") as f:
        return model, pickle.load(f)


def normalise(vn: Any, obs: np.ndarray) -> np.ndarray:
    x = (obs - vn.obs_rms.mean) / np.sqrt(vn.obs_rms.var + vn.epsilon)
    return np.clip(x, -vn.clip_obs, vn.clip_obs).astype(np.float32)


def states(model: Any, vn: Any, steps: int = 1000) -> np.ndarray:
    """The observations of ``steps`` steps from rest under the model's deterministic actions."""
    env = gym.make("RollerRacer-v0", action_mode="velocity", phase_clock=None)
    obs, _ = env.reset(seed=1)
    out = []
    for _ in range(steps):
        out.append(obs)
        action, _ = model.predict(normalise(vn, obs)[None], deterministic=True)
        obs, *_ = env.step(action[0])
    return np.array(out)


def main(args: Args) -> None:
    moving = states(*load(args, args.good_seed))[500:]
    print(f"seed {args.good_seed}'s gait: v1 {moving[:, 2].min():.2f}-{moving[:, 2].max():.2f} m/s")
    for seed in args.stuck_seeds:
        model, vn = load(args, seed)
        own = states(model, vn, 500)
        for name, s in (("its own states", own), ("a moving vehicle's", moving)):
            x = normalise(vn, s)
            a, _ = model.predict(x, deterministic=True)
            print(
                f"seed {seed} at {args.steps} steps, {name}: actions {a.min():+.3f} to "
                f"{a.max():+.3f}, inputs clipped {np.mean(np.abs(x) >= vn.clip_obs):.0%}, "
                f"spread of v1 {np.sqrt(vn.obs_rms.var[2]):.3f} m/s, last phi {own[-1, 0]:+.3f}"
            )


if __name__ == "__main__":
    main(Args())
