"""The benchmark on ``RollerRacerGoal-v0``: reaching goals 5 to 20 m away in any direction,
scored by the share reached and the time score.

    roller-racer benchmark --task RollerRacerGoal-v0                 (the grid, resuming)
    roller-racer benchmark --task RollerRacerGoal-v0 --algos ppo --seeds 0-4 --commit
    roller-racer benchmark --task RollerRacerGoal-v0 --report-only

**The entries** (``GRID``) are SB3 algorithms of ``roller-racer train``, each with its package
config and the changes it makes for the task (``GOAL_SET`` and its own): the task's env id,
the goal seen from the vehicle (``roller_racer.goal_policies``, on the raw Dict: the
observation is not normalised), a phase clock of the best stroke's period, and every
evaluation on 50 goals (reset seeds 200000..), the model kept by their mean time score
(which counts a goal not reached as 0). Both learn from the dense reward: ``ppo`` as it
is, ``sac-her`` relabelled by HER's buffer with 16-step returns
(``roller_racer.her.NStepHerReplayBuffer``).

**The score** of a run is the task's own on goals no run trains or is selected on: the 200
goals of reset seeds 100000..100199 (``task_score.goal_scores``), the ones the reference
controller is measured on (docs/tasks.md). Issue #29's target: at least 0.95 of them reached,
and a median time score above the reference controller's.

The report (``docs/benchmark-goal.md``, a plot in ``docs/benchmark-goal/``) aggregates with
rliable, the goals as its tasks: the IQM of the (runs x goals) time scores with a 95%
stratified-bootstrap interval, beside each run's share reached and median. The reference
row (``REFERENCES``: ``GoalStroke.from_analysis()``) is measured once on the same goals,
into ``<results>/references/``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files, tasks
from roller_racer.lab.cli import UserError
from roller_racer.lab.grid import references
from roller_racer.sections import fill

#: the task of this grid
TASK = "RollerRacerGoal-v0"
#: the id its committed agents run on as registered (the task with their
#: ``env.phase_clock=0.4867``; ``training/agents/<algo>/<AGENT_TASK>_1``)
AGENT_TASK = "RollerRacerGoal-v1"
RESULTS = Path("training/benchmark") / TASK
REPORT = Path("docs/benchmark-goal.md")
#: the task's record in the registry
RECORD = tasks.get(TASK)
#: what every entry's config changes for the task (train's --set): the record's
GOAL_SET = RECORD.train_set
#: The entries: name -> (config of configs/, number of seeds, evaluation interval in env
#: steps, config overrides as train's --set).
GRID: dict[str, tuple[str, int, int, str]] = {
    "ppo": (
        "ppo.yaml",
        5,
        250_000,
        "policy=roller_racer.goal_policies.GoalActorCriticPolicy,policy_kwargs.log_std_init=0.0,"
        "hyperparams.batch_size=512,hyperparams.sde_sample_freq=4,"
        "hyperparams.learning_rate=lin_0.0003,total_timesteps=3000000",
    ),
    "sac-her": (
        "sac.yaml",
        5,
        50_000,
        "policy=roller_racer.goal_policies.GoalSACPolicy,total_timesteps=800000,"
        "hyperparams.buffer_size=800000,hyperparams.learning_starts=12000,"
        "hyperparams.gradient_steps=64,hyperparams.n_steps=1,"
        "hyperparams.replay_buffer_class=NStepHerReplayBuffer,"
        "hyperparams.replay_buffer_kwargs.n_steps=16,hyperparams.replay_buffer_kwargs.gamma=0.999,"
        "hyperparams.replay_buffer_kwargs.n_sampled_goal=4,"
        "hyperparams.replay_buffer_kwargs.goal_selection_strategy=future,"
        "hyperparams.replay_buffer_kwargs.copy_info_dict=true",
    ),
}
#: the reported goals (the record's held-out ones): reset seeds 100000..100199
HELD_OUT: dict[str, int] = {
    "episodes": RECORD.scoring().held_out.count,
    "seed": RECORD.scoring().held_out.first,
}
#: the record's target (issue #29's): the share of the reported goals reached
TARGET = RECORD.scoring().targets["success"]
#: Reference rows (the record's): name -> ``goal_stroke`` (the reference controller)
REFERENCES: dict[str, str] = references(TASK)


def entry_config(entry: str, seed: int, overrides: str | None = None) -> dict[str, Any]:
    """The training config of an entry for one seed (``overrides`` as train's --set)."""
    from roller_racer.lab.grid import sb3_entry_config

    config, _, every, own = GRID[entry]
    return sb3_entry_config(config, seed, [GOAL_SET, f"eval.every={every}", own, overrides])


def held_out(policy: Any, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A policy on the reported goals: per goal its time score, whether it was reached, its
    distance and bearing and the seconds taken; and their summary."""
    from roller_racer.lab.task_score import goal_scores, summary

    res = goal_scores(policy, TASK, env_kwargs=env_kwargs, **HELD_OUT)
    return {
        "held_out": dict(HELD_OUT),
        "scores": res["score"].tolist(),
        "success": res["success"].astype(bool).tolist(),
        "distance": res["distance"].tolist(),
        "bearing_deg": res["bearing"].tolist(),
        "seconds": [None if np.isnan(s) else float(s) for s in res["seconds"]],
        "summary": summary(res),
    }


def run_one(entry: str, seed: int, results: str, runs_dir: str, overrides: str | None) -> Path:
    """Trains one (entry, seed), scores it on the reported goals and writes its result file;
    returns the path."""
    import torch

    from roller_racer.lab import agents
    from roller_racer.lab.grid import machine
    from roller_racer.lab.grid import write_json as _write_json
    from roller_racer.lab.train import _check_config, train

    torch.set_num_threads(1)
    run_dir = Path(runs_dir) / entry / f"seed_{seed}"
    cfg = entry_config(entry, seed, overrides)
    env_kwargs = _check_config(cfg)
    m = train(cfg, env_kwargs, run_dir, seed)
    history = m["evaluations"][:-1]  # the last is the final evaluation of the last model
    policy, measured = agents.load(run_dir, "best")[:2]
    t0 = time.perf_counter()
    scores = held_out(policy, measured)
    first = next((e for e in history if e["task"]["success"] >= TARGET), None)
    result = {
        "env": TASK,
        "backend": "sb3",
        "entry": entry,
        "seed": seed,
        "algo": cfg["algo"],
        "config": GRID[entry][0],
        "entry_overrides": GRID[entry][3] or None,
        "overrides": overrides,
        "budget": int(cfg["total_timesteps"]),
        "machine": machine(),
        "jobs": int(os.environ.get("ROLLER_RACER_BENCHMARK_JOBS", "1")),
        "run_dir": str(run_dir),
        "train_seconds": m["train_seconds"],
        "eval_seconds": m["timing"]["eval_seconds"],
        "selection": {"stat": cfg["eval"]["select"], "best": m["best_score"]},
        # the first evaluation that reached TARGET of its selection goals
        "time_to_target": None
        if first is None
        else {"steps": int(first["timesteps"]), "seconds": float(first["train_seconds"])},
        "evaluations": history,
        "hyperparams": cfg.get("hyperparams"),
        **scores,
        "score_seconds": time.perf_counter() - t0,
    }
    path = Path(results) / entry / f"seed_{seed}.json"
    _write_json(path, result)  # a file is there only once the run has finished
    return path


def measure_references(results: Path, root: Path = Path(".")) -> list[Path]:
    """Measures the reference rows that have no result file yet; returns the files written."""
    from roller_racer import GoalStroke
    from roller_racer.lab.grid import machine, reference_path
    from roller_racer.lab.grid import write_json as _write_json

    written = []
    for name, source in REFERENCES.items():
        path = reference_path(results, name)
        if path.is_file():
            continue
        ctl = GoalStroke.from_analysis()
        t0 = time.perf_counter()
        data = {
            "env": TASK,
            "backend": "reference",
            "reference": name,
            "source": source,
            "controller": repr(ctl),
            "env_kwargs": {},
            **held_out(ctl, {}),
            "machine": machine(),
            "score_seconds": time.perf_counter() - t0,
        }
        _write_json(path, data)
        s = data["summary"]
        print(f"reference {name}: reached {s['success']:.3f}, median {s['median']:.3f}")
        written.append(path)
    return written


def load_results(results: Path) -> dict[str, list[dict[str, Any]]]:
    """The finished runs, by entry (in GRID's order), each list by seed."""
    from roller_racer.lab import grid

    return grid.load_results(results, GRID)


def load_references(results: Path) -> list[dict[str, Any]]:
    """The measured reference rows, in REFERENCES' order."""
    from roller_racer.lab import grid

    return grid.load_references(results, REFERENCES)


def summarise(
    runs: list[dict[str, Any]], reference_median: float | None, reps: int = 2000
) -> dict[str, Any]:
    """The aggregate figures of one entry's runs."""
    from rliable import library as rly

    from roller_racer.lab.grid import bootstrap_seed, iqm

    x = np.array([r["scores"] for r in runs], dtype=float)
    with bootstrap_seed():
        est, ci = rly.get_interval_estimates({"x": x}, lambda s: np.array([iqm(s)]), reps=reps)
    reached = [r["summary"]["success"] for r in runs]
    medians = [r["summary"]["median"] for r in runs]
    above = reference_median if reference_median is not None else np.inf
    t = [r["time_to_target"]["seconds"] for r in runs if r.get("time_to_target")]
    return {
        "seeds": len(runs),
        "budget": runs[0].get("budget"),
        "iqm": float(est["x"][0]),
        "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
        "median_reached": float(np.median(reached)),
        "min_reached": float(np.min(reached)),
        "median_of_medians": float(np.median(medians)),
        "meet_target": sum(
            s >= TARGET and m > above for s, m in zip(reached, medians, strict=True)
        ),
        "median_train_seconds": float(np.median([r["train_seconds"] for r in runs])),
        "median_seconds_to_target": float(np.median(t)) if len(t) > len(runs) / 2 else None,
        "reached_target": len(t),
    }


def write_report(results: Path, report: Path) -> dict[str, Any]:
    """The tables and the plot of docs/benchmark-goal.md from the result files, into its
    marked sections (the prose around them is written by hand and kept)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = load_results(results)
    refs = load_references(results)
    if not data and not refs:
        raise UserError(f"no results under {results}")
    figs = report.with_suffix("")
    figs.mkdir(parents=True, exist_ok=True)
    ref_median = refs[0]["summary"]["median"] if refs else None
    summary = {e: summarise(runs, ref_median) for e, runs in data.items()}

    # every goal's time score against its bearing: the runs of each entry, and the reference
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i, (e, runs) in enumerate(data.items()):
        b = np.concatenate([r["bearing_deg"] for r in runs])
        sc = np.concatenate([r["scores"] for r in runs])
        ax.scatter(b, sc, s=5, color=f"C{i}", alpha=0.5, label=f"{e} ({len(runs)} seeds)")
    for ref in refs:
        ax.scatter(
            ref["bearing_deg"], ref["scores"], s=8, marker="x", color="k", label=ref["reference"]
        )
    ax.set_xlabel("goal bearing from the start heading (deg)")
    ax.set_ylabel("time score (0: not reached)")
    ax.set_xticks(range(-180, 181, 45))
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.save(figs / "scores.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    machines = sorted(
        {
            f"{r['machine']['cpu']} ({r['machine'].get('cpu_id', '?')}), "
            f"{r['machine']['cores']} cores"
            for rs in data.values()
            for r in rs
        }
    )

    def fmt(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    table = [
        "| entry | seeds | budget | time score IQM [95% CI] | median time score (median of"
        " the seeds') | goals reached (median; worst seed) | seeds meeting the target |"
        " training s (median) | training s to 0.95 reached on the selection goals (median) |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for e, s in summary.items():
        table.append(
            f"| {e} | {s['seeds']} | {fmt(s['budget'], ',')} | {s['iqm']:.3f} "
            f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {s['median_of_medians']:.3f} | "
            f"{s['median_reached']:.3f}; {s['min_reached']:.3f} | "
            f"{s['meet_target']} of {s['seeds']} | {s['median_train_seconds']:.0f} | "
            f"{fmt(s['median_seconds_to_target'], '.0f')} ({s['reached_target']} reached) |"
        )
    table += ["", f"Machine: {'; '.join(machines) or '-'}."]
    references = [
        "| reference | goals reached | median time score | 10th percentile |",
        "|---|---:|---:|---:|",
    ]
    for ref in refs:
        s = ref["summary"]
        references.append(
            f"| {ref['reference']} | {s['success']:.3f} | {s['median']:.3f} | {s['p10']:.3f} |"
        )
    runs_table = [
        "| entry | seed | goals reached | median time score | 10th percentile | behind "
        "(>= 135 deg): reached; median | training s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for e, runs in data.items():
        for r in runs:
            s = r["summary"]
            behind = np.abs(np.array(r["bearing_deg"])) >= 135
            won, sc = np.array(r["success"], dtype=bool), np.array(r["scores"])
            runs_table.append(
                f"| {e} | {r['seed']} | {s['success']:.3f} | {s['median']:.3f} | "
                f"{s['p10']:.3f} | {won[behind].mean():.3f}; {np.median(sc[behind]):.3f} | "
                f"{r['train_seconds']:.0f} |"
            )
    plots = [f"![every goal's time score against its bearing]({figs.name}/scores.png)"]
    text = report.read_text() if report.is_file() else f"# Benchmark on {TASK}\n"
    for mark, body in (
        ("benchmark-goal-table", table),
        ("benchmark-goal-references", references),
        ("benchmark-goal-plots", plots),
        ("benchmark-goal-runs", runs_table),
    ):
        text = fill(text, mark, "\n".join(body), append=True)
    files.write_text(report, text)
    print(f"wrote {report} and {figs}/scores.png")
    return summary


def check_entries(entries: list[str], overrides: str | None) -> None:
    """Every entry's config loads and builds (a UserError otherwise), before any run."""
    from roller_racer.lab.train import _check_config

    for e in entries:
        _check_config(entry_config(e, 0, overrides))


def run_grid(
    entries: list[str],
    seeds: list[int] | None,
    results: Path,
    runs_dir: str,
    overrides: str | None,
    commit: bool,
    jobs: int,
    ray_address: str | None = None,
) -> None:
    """Runs the runs of ``entries`` (each its own seeds, or ``seeds``) that have no result
    file, ``jobs`` at a time or on the Ray cluster at ``ray_address``
    (``grid.run_task_entries``); with ``commit`` commits each result file as it comes."""
    from roller_racer.lab import grid

    counts = {e: GRID[e][1] for e in GRID}
    rest = (runs_dir, overrides)
    grid.run_task_entries(
        TASK, counts, entries, seeds, results, run_one, rest, commit, jobs, ray_address
    )
