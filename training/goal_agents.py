"""Trained agents of the goal task on the reference controller's held-out goals (issue #29,
items 3 and 4).

``--run DIR --export DEST`` scores the best model of a ``roller-racer train`` run of
RollerRacerGoal-v0 on the 200 held-out goals (reset seeds 100000-100199, the ones
``goal_reference.py`` drives the reference controller to; runs select their model on goals
from 200000) and commits it in rl-zoo3's layout at DEST
(``training/agents/<algo>/RollerRacerGoal-v1_<n>``: the task with its phase clock) with the
figures in its result.json.
``--report`` (also after an export) writes the committed goal agents' table beside the
reference controller's into docs/tasks.md (sections ``goal-agents`` and, per agent,
``goal-<algo>``, by distance and bearing) and the paths of each agent and the reference to
a ring of goals, docs/goal/ring.png.

    python training/goal_agents.py --run runs/goal_ppo_0 \
        --export training/agents/ppo/RollerRacerGoal-v1_1
    python training/goal_agents.py --report
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from goal_reference import FIGURES, FIRST_SEED, PAGE, RESULT, ring, tables

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "training" / "agents"
ENV_ID = "RollerRacerGoal-v0"
#: the id the goal agents run on as registered (RollerRacerGoal-v0 with their phase clock)
AGENT_ID = "RollerRacerGoal-v1"
GOALS = 200


def measure(folder: Path) -> dict[str, Any]:
    """The best model of ``folder`` (a run or a committed agent) on the held-out goals."""
    from roller_racer.lab import agents
    from roller_racer.lab.grid import machine
    from roller_racer.lab.task_score import goal_scores
    from roller_racer.tasks import GOAL_TASKS

    loaded = agents.load(folder)
    res = goal_scores(loaded.policy, ENV_ID, GOALS, FIRST_SEED, loaded.env_kwargs)
    limit = GOAL_TASKS[ENV_ID].max_episode_steps * 0.02
    metrics = folder / "metrics.json"
    train = json.loads(metrics.read_text()) if metrics.is_file() else {}
    return {
        "env": AGENT_ID,
        "backend": "sb3",
        "algo": loaded.cfg["algo"],
        "seed": loaded.cfg.get("seed"),
        "env_kwargs": loaded.env_kwargs,
        "reset_seeds": [FIRST_SEED, FIRST_SEED + GOALS - 1],
        "total_timesteps": train.get("total_timesteps"),
        "train_seconds": train.get("train_seconds"),
        "distance": res["distance"].tolist(),
        "bearing_deg": res["bearing"].tolist(),
        "success": res["success"].astype(bool).tolist(),
        "time_score": res["score"].tolist(),
        # the time taken; the time limit for a goal not reached
        "seconds": np.where(np.isnan(res["seconds"]), limit, res["seconds"]).tolist(),
        "machine": machine(),
    }


def committed() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{AGENT_ID}_*/result.json"))


def summary_row(name: str, r: dict[str, Any]) -> str:
    won, score = np.array(r["success"], dtype=bool), np.array(r["time_score"])
    behind = np.abs(np.array(r["bearing_deg"])) >= 135
    q25, q75 = np.percentile(score, [25, 75])
    return (
        f"| {name} | {won.mean():.3f} | {won[behind].mean():.3f} | {np.median(score):.3f} | "
        f"{q25:.3f}-{q75:.3f} | {np.median(score[behind]):.3f} |"
    )


def sac_her_probes() -> str:
    """The table of the SAC with HER probes (``training/experiments/goal-sac-her/``, runs of
    ``roller-racer train`` with the config's overrides): each run's best evaluation on its
    selection goals (reset seeds 200000.., 50 goals) and its last."""
    rows = [
        "| run | replay buffer | gradient steps per 64 env steps | gamma | steps | "
        "best: reached; median time score (at steps) | last: reached; median | "
        "the best model on the 200 held-out goals: reached; median |",
        "|---|---|---:|---:|---:|---|---|---|",
    ]
    for path in sorted((ROOT / "training" / "experiments" / "goal-sac-her").glob("*.json")):
        r = json.loads(path.read_text())
        h = r["config"]["hyperparams"]
        kw = h.get("replay_buffer_kwargs") or {}
        buffer = h["replay_buffer_class"]
        if "n_steps" in kw:
            buffer += f" ({kw['n_steps']} steps)"
        best = max(r["evaluations"], key=lambda e: e["task"]["mean"])
        last = r["evaluations"][-1]
        rows.append(
            f"| {r['algo']} {r['run']} | {buffer} | {h['gradient_steps']} | {h['gamma']:g} | "
            f"{r['config']['total_timesteps']:,} | {best['task']['success']:.2f}; "
            f"{best['task']['median']:.3f} ({best['timesteps']:,}) | "
            f"{last['task']['success']:.2f}; {last['task']['median']:.3f} | "
            + (
                f"{np.mean(r['held_out']['success']):.3f}; "
                f"{np.median(r['held_out']['time_score']):.3f} |"
                if "held_out" in r
                else "- |"
            )
        )
    return "\n".join(rows)


def report() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roller_racer.lab import agents
    from roller_racer.sections import fill_page

    rows = [
        "| controller | goals reached | behind (>= 135 deg) | median time score | "
        "interquartile range | median behind |",
        "|---|---:|---:|---:|---:|---:|",
        summary_row("reference (GoalStroke)", json.loads(RESULT.read_text())),
    ]
    sections: dict[str, str] = {}
    found = committed()
    for folder in found:
        r = json.loads((folder / "result.json").read_text())
        name = f"{folder.parent.name} `{folder.relative_to(ROOT)}`"
        rows.append(summary_row(name, r))
        sections[f"goal-{folder.parent.name}"] = tables(r)[0]
    sections["goal-agents"] = "\n".join(rows)
    sections["goal-sac-her"] = sac_her_probes()
    fill_page(PAGE, sections)
    fig, axes = plt.subplots(1, 1 + len(found), figsize=(6 * (1 + len(found)), 6))
    axes = np.atleast_1d(axes)
    ring(axes[0])
    for ax, folder in zip(axes[1:], found, strict=True):
        loaded = agents.load(folder)
        ring(ax, loaded.policy, loaded.env_kwargs, f"{folder.parent.name} to the same goals")
    lim = max(max(abs(v) for v in ax.get_xlim() + ax.get_ylim()) for ax in axes)
    for ax in axes:
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURES / "ring.png", dpi=90)
    plt.close(fig)
    print(f"wrote {PAGE} and {FIGURES / 'ring.png'}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", help="a roller-racer train run of RollerRacerGoal-v0")
    ap.add_argument("--export", help="commit its best model here (the zoo's layout)")
    ap.add_argument("--report", action="store_true", help="write the docs' tables and plot")
    args = ap.parse_args(argv)
    if args.run:
        from roller_racer.lab import agents

        r = measure(Path(args.run))
        won = np.array(r["success"])
        print(
            f"[goal-agents] {args.run}: {won.mean():.3f} of {len(won)} goals reached, "
            f"median time score {np.median(r['time_score']):.3f}"
        )
        if args.export:
            agents.export(Path(args.export), agents.locate(Path(args.run)), r)
            args.report = True
    if args.report:
        report()


if __name__ == "__main__":
    main()
