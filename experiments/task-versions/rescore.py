"""The committed agents on the ids they now live under, scored as registered (issue #52).

Question: what does each committed agent of the randomised and the prototype tasks score on
the id it runs on exactly as registered (version 1's bound: each vehicle's best waisted
stroke), and is that its version-0 score times the ratio of the two bounds (the same
vehicles, the same trajectories)?

    .venv/bin/python experiments/task-versions/rescore.py      # writes rescore.json here
    .venv/bin/python experiments/task-versions/rescore.py --page   # its table into docs/tasks.md

Each agent drives the task's 64 held-out episodes (reset seeds 0-63) through
``task_score.task_scores`` after ``tasks.check_agent`` has found its keywords to be the id's
own, so the env is ``gym.make_vec(id)``'s.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from roller_racer import files, tasks
from roller_racer.lab import agents
from roller_racer.lab.robustness import summary
from roller_racer.lab.task_score import task_scores

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
A = ROOT / "training" / "agents"
B = ROOT / "training" / "benchmark"
#: agent folder -> (the id it runs on, its version-0 result file with per-episode scores)
AGENTS = {
    "ppo/RollerRacerPrototype-v1_1": (
        "RollerRacerPrototype-v1",
        "RollerRacerPrototype-v0/ppo",
    ),
    "ppo_teacher_waist/RollerRacerRandom-v0_1": ("RollerRacerRandom-v1", None),
    **{
        f"{a}/RollerRacerRandomSteadyAxis-v0_1": (
            "RollerRacerRandomSteadyAxis-v0",
            f"RollerRacerRandom-v0/{a}",
        )
        for a in ("ppo", "sac", "td3", "a2c", "ppo_lstm")
    },
    **{
        f"{f}/RollerRacerRandom-v0_{n}": ("RollerRacerRandom-v1", None)
        for f in ("ppo_teacher_waist", "ppo_teacher_student")
        for n in (1, 2, 3)
    },
}


def version_0_bounds(env_id: str, n: int, first: int) -> np.ndarray:
    """What ``env_id``'s score divides episodes ``first .. first + n - 1`` by: Table II's
    bound where it scores over the nominal bound, else ``info["bound"]`` at their reset."""
    import gymnasium as gym

    from roller_racer import analysis

    if tasks.get(env_id).kwargs.get("score_bound") == "nominal":
        return np.full(n, analysis.optimal_stroke()["speed"])
    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    _, info = env.reset(seed=first)
    return np.asarray(info["bound"], dtype=float)


def table(done: dict) -> str:
    """The agents' table of docs/tasks.md (section ``task-versions-agents``)."""
    rows = [
        "| agent | runs on | median | 10th pct | worst | max | version 0: median (of its bound) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, r in done.items():
        s = r["summary"]
        old = r.get("v0", {}).get("summary", {}).get("median")
        was = "" if old is None else f"{old:.3f} ({r['v0']['file'].split('/')[0]})"
        rows.append(
            f"| `{name}` | `{r['env']}` | {s['median']:.3f} | {s['p10']:.3f} | "
            f"{s['worst']:.3f} | {max(r['scores']):.4f} | {was} |"
        )
    return "\n".join(rows)


def main() -> None:
    out = HERE / "rescore.json"
    if sys.argv[1:] == ["--page"]:
        from roller_racer.sections import fill_page

        fill_page(
            ROOT / "docs/tasks.md", {"task-versions-agents": table(json.loads(out.read_text()))}
        )
        return
    done = json.loads(out.read_text()) if out.is_file() else {}
    for name, (task, v0) in AGENTS.items():
        if name in done:
            continue
        t = time.time()
        loaded = agents.load(A / name)
        tasks.check_agent(task, agents.measured_env_kwargs(loaded.cfg), name)
        seeds = tasks.get(task).scoring().held_out
        res = task_scores(loaded.policy, task, seeds.count, seeds.first, loaded.env_kwargs)
        row = {
            "env": task,
            "backend": "sb3",
            "agent": name,
            "summary": summary(res["score"]),
            "scores": res["score"].tolist(),
            "bounds": res["bound"].tolist(),
            "seconds": time.time() - t,
        }
        if v0 is not None:  # the run the agent was kept from: its config's seed
            f = f"{v0}/seed_{loaded.cfg['seed']}.json"
            old = json.loads((B / f).read_text())
            row["v0"] = {"file": f, "summary": old["summary"]}
            # the same episodes' progress (m/s): the score times its bound
            v0_bound = version_0_bounds(old["env"], seeds.count, seeds.first)
            idx = old.get("vehicles", list(range(len(old["scores"]))))
            was = np.asarray(old["scores"]) * v0_bound[idx]
            now = res["score"][idx] * res["bound"][idx]
            gap = np.abs(now - was)
            row["v0"]["progress_gap"] = {
                "episodes": len(idx),
                "within_1e-6": int((gap <= 1e-6).sum()),
                "largest_m_per_s": float(gap.max()),
            }
        done[name] = row
        files.write_json(out, done)
        print(name, task, {k: round(v, 3) for k, v in row["summary"].items()}, file=sys.stderr)


if __name__ == "__main__":
    main()
