"""The goal-reaching task's reference controller on held-out goals (issue #29, item 2).

``GoalStroke.from_analysis()`` (the stroke steered by its offset, pure pursuit) drives
``RollerRacerGoal-v0`` from ``--goals`` resets (seeds 100000 on, apart from any training
seeds), one episode each, all in one vector env: its success, its time scores by the goal's
distance and bearing, and its slowest goals (what the task's time limit must allow). Then
it drives to a ring of 8 goals 10 m away (reset seeds whose drawn goal falls within 3
degrees of each of the 8 bearings, with the distance fixed at 10 m) and plots the paths.

Writes ``training/experiments/goal-reference/result.json``, the tables into docs/tasks.md's
sections ``goal-reference`` and ``goal-reference-slowest``, and docs/goal/reference_ring.png
and docs/goal/reference_scores.png.

    python training/goal_reference.py --goals 200
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "training" / "experiments" / "goal-reference" / "result.json"
PAGE = ROOT / "docs" / "tasks.md"
FIGURES = ROOT / "docs" / "goal"
ENV_ID = "RollerRacerGoal-v0"
FIRST_SEED = 100_000
DISTANCES = ((5, 10), (10, 15), (15, 20.01))
BEARINGS = ((0, 45), (45, 90), (90, 135), (135, 180.01))


def drive(envs: Any, ctl: Any, obs: dict[str, np.ndarray], steps: int, trace: bool = False):
    """One episode per env: success, time score, steps taken (and P's path in the start
    frame with ``trace``)."""
    n = envs.num_envs
    done, won = np.zeros(n, bool), np.zeros(n, bool)
    score, taken = np.zeros(n), np.zeros(n, int)
    paths = [[p.copy()] for p in obs["achieved_goal"]] if trace else None
    st = None
    for k in range(steps):
        a, st = ctl.predict(obs, st)
        obs, _, term, trunc, info = envs.step(a)
        if paths is not None:
            for i in np.flatnonzero(~done):
                paths[i].append(obs["achieved_goal"][i].copy())
        new = (term | trunc) & ~done
        if new.any():
            won[new] = info["is_success"][new]
            score[new] = info["time_score"][new]
            taken[new] = k + 1
            done |= new
        if done.all():
            break
    return won, score, taken, paths


def measure(goals: int) -> dict[str, Any]:
    from roller_racer import GoalStroke, RollerRacerGoalVectorEnv
    from roller_racer.lab.grid import machine
    from roller_racer.tasks import GOAL_TASKS

    ctl = GoalStroke.from_analysis()
    task = GOAL_TASKS[ENV_ID]
    steps = task.max_episode_steps
    envs = RollerRacerGoalVectorEnv(num_envs=goals, max_episode_steps=steps, **task.kwargs)
    seeds: list[int | None] = [FIRST_SEED + i for i in range(goals)]
    obs, _ = envs.reset(seed=seeds)
    goal = obs["desired_goal"].copy()
    won, score, taken, _ = drive(envs, ctl, obs, steps)
    return {
        "env": ENV_ID,
        "backend": "reference",
        "controller": repr(ctl),
        "max_episode_steps": steps,
        "dt": float(envs.dt),
        "reset_seeds": [FIRST_SEED, FIRST_SEED + goals - 1],
        "distance": np.hypot(goal[:, 0], goal[:, 1]).tolist(),
        "bearing_deg": np.degrees(np.arctan2(goal[:, 1], goal[:, 0])).tolist(),
        "success": won.tolist(),
        "time_score": score.tolist(),
        "seconds": (taken * float(envs.dt)).tolist(),
        "machine": machine(),
    }


def ring(
    ax: Any, ctl: Any = None, env_kwargs: dict[str, Any] | None = None, title: str | None = None
) -> None:
    """The paths of ``ctl`` (default: the reference controller; its env ``env_kwargs``) to
    8 goals 10 m away, one per 45 degrees."""
    from roller_racer import GoalStroke, RollerRacerGoalEnv, RollerRacerGoalVectorEnv

    ctl = GoalStroke.from_analysis() if ctl is None else ctl
    kw: dict[str, Any] = {"goal_min_distance": 10.0, "goal_max_distance": 10.0}
    probe = RollerRacerGoalEnv(**kw)
    seeds: list[int | None] = []
    for target in range(0, 360, 45):
        for s in range(FIRST_SEED, FIRST_SEED + 20_000):
            o, _ = probe.reset(seed=s)
            b = np.degrees(np.arctan2(o["desired_goal"][1], o["desired_goal"][0])) % 360
            if min(abs(b - target), 360 - abs(b - target)) <= 3.0 and s not in seeds:
                seeds.append(s)
                break
    envs = RollerRacerGoalVectorEnv(
        num_envs=len(seeds), max_episode_steps=3000, **(env_kwargs or {}), **kw
    )
    obs, _ = envs.reset(seed=seeds)
    goals = obs["desired_goal"].copy()
    won, score, taken, paths = drive(envs, ctl, obs, 3000, trace=True)
    for i, p in enumerate(paths or []):
        xy = np.array(p)
        (line,) = ax.plot(xy[:, 0], xy[:, 1], lw=1.0)
        ax.plot(*goals[i], "o", color=line.get_color(), ms=5)
        ax.add_patch(
            __import__("matplotlib.patches").patches.Circle(
                goals[i], 0.5, fill=False, color=line.get_color(), lw=0.8
            )
        )
        ax.annotate(
            f"{taken[i] * envs.dt:.0f} s",
            goals[i],
            textcoords="offset points",
            xytext=(6, 6),
            fontsize=8,
        )
    ax.plot(0, 0, "k^", ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("x along the start heading (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or "reference controller to 8 goals 10 m away (time to reach)")


def tables(r: dict[str, Any]) -> tuple[str, str]:
    """A result's table by distance and bearing (each cell: the share reached; the median
    time score and the number of goals), and its five slowest goals."""
    d, b = np.array(r["distance"]), np.abs(np.array(r["bearing_deg"]))
    won, score, secs = np.array(r["success"]), np.array(r["time_score"]), np.array(r["seconds"])
    bands = " | ".join(f"bearing {lo}-{int(hi)} deg" for lo, hi in BEARINGS)
    head = f"| distance (m) | {bands}"
    rows = [head + " | all |", "|---|" + "---:|" * (len(BEARINGS) + 1)]

    def cell(m: np.ndarray) -> str:
        if not m.any():
            return "-"
        return f"{won[m].mean():.2f}; {np.median(score[m]):.3f} (n={m.sum()})"

    for lo, hi in (*DISTANCES, (5, 20.01)):
        dm = (d >= lo) & (d < hi)
        name = "all" if (lo, hi) == (5, 20.01) else f"{lo}-{int(hi)}"
        cells = [cell(dm & (b >= blo) & (b < bhi)) for blo, bhi in BEARINGS]
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {cell(dm)} |")
    slow = np.argsort(-secs)[:5]
    srows = ["| time (s) | distance (m) | bearing (deg) | time score |", "|---:|---:|---:|---:|"]
    for i in slow:
        srows.append(f"| {secs[i]:.1f} | {d[i]:.1f} | {r['bearing_deg'][i]:.0f} | {score[i]:.3f} |")
    return "\n".join(rows), "\n".join(srows)


def report(r: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roller_racer.sections import fill_page

    d, score = np.array(r["distance"]), np.array(r["time_score"])
    table, slowest = tables(r)
    fill_page(PAGE, {"goal-reference": table, "goal-reference-slowest": slowest})
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 6))
    ring(ax)
    fig.tight_layout()
    fig.savefig(FIGURES / "reference_ring.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    sc = ax.scatter(r["bearing_deg"], score, c=d, s=12, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="goal distance (m)")
    ax.set_xlabel("goal bearing from the start heading (deg)")
    ax.set_ylabel("time score")
    ax.set_title(f"reference controller, {len(d)} held-out goals")
    fig.tight_layout()
    fig.savefig(FIGURES / "reference_scores.png", dpi=110)
    plt.close(fig)
    print(f"wrote {PAGE} and {FIGURES}/reference_*.png")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--goals", type=int, default=200)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    if args.report_only:
        r = json.loads(RESULT.read_text())
    else:
        from roller_racer.files import write_json

        r = measure(args.goals)
        write_json(RESULT, r)
        won = np.array(r["success"])
        print(
            f"[reference] {won.mean():.3f} of {len(won)} goals reached, median time score "
            f"{np.median(r['time_score']):.3f}, slowest {max(r['seconds']):.1f} s"
        )
    report(r)


if __name__ == "__main__":
    main()
