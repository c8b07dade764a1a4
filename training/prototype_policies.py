"""The prototype task's policies (issue #28, item 4): docs/prototype.md's picture of the paths.

Drives the committed agent of RollerRacerPrototype-v0 and Table II's best stroke (open loop)
on the first eight reported episodes of the task (reset seeds 0..7: each its own vehicle,
hinge offset and noise), 300 s from rest, and draws P's path in each episode's own frame: x
along the heading it started with, the axis the task scores along. The scored part (the
last 100 s) is drawn thick.

    python training/prototype_policies.py         # writes docs/prototype/policies.png
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roller_racer import RollerRacerVectorEnv, tasks  # noqa: E402
from roller_racer.lab import agents, benchmark, task_score  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASK = "RollerRacerPrototype-v0"
AGENT = ROOT / "training" / "agents" / "ppo" / "RollerRacerPrototype-v1_1"
EPISODES = 8


def paths(policy: Any, env_kwargs: dict[str, Any], n: int) -> tuple[np.ndarray, np.ndarray]:
    """P's path in each episode's start frame (steps + 1, n, 2), and the episodes' scores."""
    kw = task_score.task_kwargs(TASK, env_kwargs)
    steps = tasks.TASKS[TASK].max_episode_steps
    env = RollerRacerVectorEnv(n, max_episode_steps=None, **kw)
    obs, info = env.reset(seed=list(range(n)))
    psi0 = np.array([env.state_dict(i)["psi"] for i in range(n)])
    c, s = np.cos(psi0), np.sin(psi0)
    out = np.zeros((steps + 1, n, 2))
    state, start = None, np.ones(n, dtype=bool)
    for k in range(1, steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start[:] = False
        obs, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
        x, y = info["x"], info["y"]
        out[k] = np.stack([x * c + y * s, -x * s + y * c], axis=1)
    return out, np.asarray(info["score"])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "prototype" / "policies.png"))
    args = ap.parse_args(argv)
    learned, kw = agents.load(AGENT)[:2]
    made = benchmark.reference_policy("nominal_stroke", ROOT)
    assert made is not None  # a gait: always built
    stroke, stroke_kw = made[:2]
    runs = {
        "Table II's best stroke, open loop": paths(stroke, stroke_kw, EPISODES),
        f"PPO ({AGENT.relative_to(ROOT)})": paths(learned, kw, EPISODES),
    }
    k0 = int(round(tasks.SCORE_FROM / 0.02))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, (name, (p, score)) in zip(axes, runs.items(), strict=True):
        for i in range(EPISODES):
            (line,) = ax.plot(p[: k0 + 1, i, 0], p[: k0 + 1, i, 1], lw=0.8)
            ax.plot(
                p[k0:, i, 0], p[k0:, i, 1], lw=2.2, color=line.get_color(), label=f"{score[i]:.2f}"
            )
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("along the start heading (m)")
        ax.set_ylabel("across it (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(title="score", fontsize=7, title_fontsize=8, loc="best")
    fig.suptitle(
        f"{TASK}: P over 300 s from rest, reset seeds 0..{EPISODES - 1} (thick: the scored 100 s)",
        fontsize=10,
    )
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
