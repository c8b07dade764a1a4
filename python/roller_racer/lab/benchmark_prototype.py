"""The benchmark on ``RollerRacerPrototype-v0``: the prototype as the paper measured it,
scored as the task scores it.

    roller-racer benchmark --task RollerRacerPrototype-v0                 (the grid, resuming)
    roller-racer benchmark --task RollerRacerPrototype-v0 --seeds 0-4 --commit
    roller-racer benchmark --task RollerRacerPrototype-v0 --report-only

**The entries** (``GRID``) are SB3 algorithms of ``roller-racer train``, each with its package
config and ``TASK_SET``, the changes every entry makes for the task: the task's env id (the
hinge's zero off by up to 0.02 rad, play, sensor noise and a late command, on a vehicle within
+-5% of Table II), the reward along the heading the episode started with
(``reward_axis="start_heading"``: the axis the task scores along, and the observation's
heading is then the heading turned since the reset, what a gyro would give), each env's
reward over its own vehicle's bound, and every evaluation on 16 episodes of the task itself
(reset seeds 100000..), the model kept by their mean score (which counts an episode lost
to a stall or a spin, where the median would not).

**The score** of a run is the task's own, on episodes no run trains or is selected on: the
64 episodes of reset seeds 0..63 (``task_score.task_scores``: 300 s from rest, the progress
over the last 100 s along the start heading over the nominal bound), with the heading's
drift over the scored part (rad/min). Issue #28's target: a median >= 0.95.

The report (``docs/benchmark-prototype.md``, a plot in ``docs/benchmark-prototype/``)
aggregates with rliable, the episodes as its tasks: the IQM of the (runs x episodes) scores
with a 95% stratified-bootstrap interval, beside each run's median, 10th percentile and
median drift. The reference rows (``REFERENCES``: the agents of the other tasks, Table II's
best stroke) are measured once on the same episodes, into ``<results>/references/``.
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
TASK = "RollerRacerPrototype-v0"
#: the id its committed agent runs on as registered (the task with its
#: ``env.reward_axis=start_heading``; ``training/agents/ppo/<AGENT_TASK>_1``)
AGENT_TASK = "RollerRacerPrototype-v1"
RESULTS = Path("training/benchmark") / TASK
REPORT = Path("docs/benchmark-prototype.md")
#: the task's record in the registry
RECORD = tasks.get(TASK)
#: what every entry's config changes for the task (train's --set): the record's
TASK_SET = RECORD.train_set
#: The entries: name -> (config of configs/, number of seeds, evaluation interval in env
#: steps, config overrides as train's --set).
GRID: dict[str, tuple[str, int, int, str]] = {
    "ppo": (
        "ppo.yaml",
        5,
        250_000,
        "num_envs=16,hyperparams.n_steps=512,max_episode_steps=15000,total_timesteps=3000000",
    ),
}
#: the reported episodes (the record's held-out ones): reset seeds 0..63
HELD_OUT: dict[str, int] = {
    "episodes": RECORD.scoring().held_out.count,
    "seed": RECORD.scoring().held_out.first,
}
#: the record's target (issue #28's): the median score over the reported episodes
TARGET = RECORD.scoring().targets["median"]
#: Reference rows (the record's): name -> the agent's folder, or ``nominal_stroke``
#: (Table II's best stroke, open loop); measured once, on the reported episodes.
REFERENCES: dict[str, str] = references(TASK)


def entry_config(entry: str, seed: int, overrides: str | None = None) -> dict[str, Any]:
    """The training config of an entry for one seed (``overrides`` as train's --set)."""
    from roller_racer.lab.grid import sb3_entry_config

    config, _, every, own = GRID[entry]
    return sb3_entry_config(config, seed, [TASK_SET, f"eval.every={every}", own, overrides])


def held_out(policy: Any, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A policy's scores and drifts on the reported episodes, and their summary."""
    from roller_racer.lab.task_score import summary, task_scores

    res = task_scores(policy, TASK, env_kwargs=env_kwargs, **HELD_OUT)
    return {
        "held_out": dict(HELD_OUT),
        "scores": res["score"].tolist(),
        "drifts": res["drift"].tolist(),
        "summary": summary(res),
    }


def run_one(entry: str, seed: int, results: str, runs_dir: str, overrides: str | None) -> Path:
    """Trains one (entry, seed), scores it on the reported episodes and writes its result
    file; returns the path."""
    import torch

    from roller_racer.lab import agents
    from roller_racer.lab.grid import machine, time_to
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
        # the first evaluation whose median on the selection episodes reached 0.95, 0.99
        "time_to": time_to(history, 1.0, lambda e: e["task"]["median"]),
        "evaluations": history,
        "hyperparams": cfg.get("hyperparams"),
        **scores,
        "score_seconds": time.perf_counter() - t0,
    }
    path = Path(results) / entry / f"seed_{seed}.json"
    _write_json(path, result)  # a file is there only once the run has finished
    return path


def nominal_stroke() -> tuple[Any, dict[str, Any]]:
    """Table II's best stroke as a policy, and the env keywords it is driven with."""
    from roller_racer import analysis
    from roller_racer.gaits import StrokeGait

    s = analysis.optimal_stroke()
    return StrokeGait(s["amplitude"], s["rate"], s["accel"]), {"action_mode": "velocity"}


def measure_references(results: Path, root: Path = Path(".")) -> list[Path]:
    """Measures the reference rows that have no result file yet (an agent's folder that is
    not there is left out); returns the files written."""
    import torch

    from roller_racer.lab import agents
    from roller_racer.lab.grid import machine, reference_path
    from roller_racer.lab.grid import write_json as _write_json

    torch.set_num_threads(1)
    written = []
    for name, source in REFERENCES.items():
        path = reference_path(results, name)
        if path.is_file():
            continue
        if source == "nominal_stroke":
            policy, env_kwargs = nominal_stroke()
        elif (root / source).is_dir():
            policy, env_kwargs = agents.load(root / source)[:2]
        else:
            print(f"reference {name}: no {root / source}, left out", flush=True)
            continue
        t0 = time.perf_counter()
        data = {
            "env": TASK,
            "backend": "sb3",
            "reference": name,
            "source": source,
            "env_kwargs": env_kwargs,
            **held_out(policy, env_kwargs),
            "machine": machine(),
            "score_seconds": time.perf_counter() - t0,
        }
        _write_json(path, data)
        s = data["summary"]
        print(
            f"reference {name}: median {s['median']:.3f}, p10 {s['p10']:.3f}, "
            f"drift {s['drift_median']:.2f} rad/min",
            flush=True,
        )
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


def summarise(runs: list[dict[str, Any]], reps: int = 2000) -> dict[str, Any]:
    """The aggregate figures of one entry's runs."""
    from rliable import library as rly

    from roller_racer.lab.grid import bootstrap_seed, iqm

    x = np.array([r["scores"] for r in runs], dtype=float)
    with bootstrap_seed():
        est, ci = rly.get_interval_estimates({"x": x}, lambda s: np.array([iqm(s)]), reps=reps)
    medians = [r["summary"]["median"] for r in runs]
    t95 = [r["time_to"]["0.95"]["seconds"] for r in runs if (r.get("time_to") or {}).get("0.95")]
    return {
        "seeds": len(runs),
        "budget": runs[0].get("budget"),
        "iqm": float(est["x"][0]),
        "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
        "median_of_medians": float(np.median(medians)),
        "median_of_p10": float(np.median([r["summary"]["p10"] for r in runs])),
        "median_drift": float(np.median([r["summary"]["drift_median"] for r in runs])),
        "meet_target": sum(m >= TARGET for m in medians),
        "median_train_seconds": float(np.median([r["train_seconds"] for r in runs])),
        "median_seconds_to_0.95": float(np.median(t95)) if len(t95) > len(runs) / 2 else None,
        "reached_0.95": len(t95),
    }


def write_report(results: Path, report: Path) -> dict[str, Any]:
    """The tables and the plot of docs/benchmark-prototype.md from the result files, into its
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
    summary = {e: summarise(runs) for e, runs in data.items()}

    # every score against its drift: runs of an entry and references
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, (e, runs) in enumerate(data.items()):
        sc = np.concatenate([r["scores"] for r in runs])
        dr = np.concatenate([np.abs(r["drifts"]) for r in runs])
        ax.scatter(dr, sc, s=8, color=f"C{i}", label=f"{e} ({len(runs)} seeds)")
    for j, ref in enumerate(refs):
        ax.scatter(
            np.abs(ref["drifts"]),
            ref["scores"],
            s=8,
            marker="x",
            color=f"C{j + len(data)}",
            label=ref["reference"],
        )
    ax.axhline(TARGET, color="k", lw=0.8, ls=":")
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlim(left=0.0)
    ax.set_xlabel("|heading drift| over the last 100 s (rad/min)")
    ax.set_ylabel("score (progress along the start heading / nominal bound)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.save(figs / "scores.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    machines = sorted(
        {
            f"{r['machine']['cpu']}, {r['machine']['cores']} cores"
            for rs in data.values()
            for r in rs
        }
    )

    def fmt(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    table = [
        "| entry | seeds | budget | IQM [95% CI] | median (of the seeds' medians) |"
        " 10th percentile (median) | drift, rad/min (median) | seeds with median >= 0.95 |"
        " training s (median) | time to 0.95 on the selection episodes (s) |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for e, s in summary.items():
        table.append(
            f"| {e} | {s['seeds']} | {fmt(s['budget'], ',')} | {s['iqm']:.3f} "
            f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {s['median_of_medians']:.3f} | "
            f"{s['median_of_p10']:.3f} | {s['median_drift']:.3f} | "
            f"{s['meet_target']} of {s['seeds']} | {s['median_train_seconds']:.0f} | "
            f"{fmt(s['median_seconds_to_0.95'], '.0f')} ({s['reached_0.95']} reached) |"
        )
    table += ["", f"Machine: {'; '.join(machines) or '-'}."]
    references = [
        "| reference | median | 10th percentile | worst | drift, rad/min (median) |",
        "|---|---:|---:|---:|---:|",
    ]
    for ref in refs:
        s = ref["summary"]
        references.append(
            f"| {ref['reference']} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{s['drift_median']:.2f} |"
        )
    runs_table = [
        "| entry | seed | median | 10th percentile | worst | drift, rad/min (median) |"
        " training s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for e, runs in data.items():
        for r in runs:
            s = r["summary"]
            runs_table.append(
                f"| {e} | {r['seed']} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
                f"{s['drift_median']:.3f} | {r['train_seconds']:.0f} |"
            )
    plots = [f"![every score against its drift]({figs.name}/scores.png)"]
    text = report.read_text() if report.is_file() else f"# Benchmark on {TASK}\n"
    for mark, body in (
        ("benchmark-prototype-table", table),
        ("benchmark-prototype-references", references),
        ("benchmark-prototype-plots", plots),
        ("benchmark-prototype-runs", runs_table),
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
