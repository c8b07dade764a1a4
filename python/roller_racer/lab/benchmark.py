"""The benchmark: a task's grid of learners, many seeds each, scored by the task's own
``info`` score on held-out instances. Every task whose record in ``roller_racer.tasks`` has
a ``grid`` runs through this one module (the nominal, randomised, prototype and goal tasks,
and any task ``tasks.register`` adds).

    roller-racer benchmark                                    (RollerRacer-v1's grid, resuming)
    roller-racer benchmark --task RollerRacerPrototype-v1     (another task's grid)
    roller-racer benchmark --task RollerRacerGoal-v1 --algos ppo --seeds 0-4 --commit
    roller-racer benchmark --task RollerRacerPrototype-v0 --report-only

**The entries** are the record's ``grid``: an ``sb3`` entry is an SB3 config of the package
(on SBX with ``backend=sbx``: such entries are left out of a whole grid where the sbx extra is
not installed) trained with the record's ``train_set`` (the task's env id, and what every
entry changes for it) and its own overrides, evaluated on the record's selection instances,
the model kept by the selection statistic of the config (``eval.select``); a ``teacher`` entry
is ``roller-racer teacher`` with its flags (a PPO teacher on the vehicle's parameters, its
student on the observations), which keeps its last model.

**The score** of a run is the task's own ``info`` score on instances no run trains or is
selected on: the record's held-out reset seeds, every one of them scored
(``task_score.task_scores`` for a drive task, with the heading's drift over the scored
part; ``task_score.goal_scores`` for a goal task, with each goal's distance, bearing and
time), and where the record has a ``table_ii`` target, on Table II's vehicle (the task
with ``domain_randomization=0``, one episode). Each result file names its ``env`` and
``backend``; ``time_to`` holds, for each target of the record (``<statistic> >= <value>``),
the first evaluation on the selection instances that reached it (env steps and training
seconds), or None. A run whose result file exists is not run again (a grid cut off resumes;
a run a kill cut off resumes from its last resume point); ``--commit`` commits each file as
it comes; ``--jobs`` runs that many at a time, ``--ray-address`` runs them on a Ray cluster.

The report (``docs/benchmark-<task>.md``, a plot beside it) aggregates with rliable, the
instances as its tasks: the IQM of the (runs x instances) scores with a 95%
stratified-bootstrap interval, beside the median over the seeds of each statistic of the
record, and the seeds that meet every target. The reference rows (the record's
``references``: committed agents, or the gaits ``nominal_stroke``, ``own_stroke`` and
``goal_stroke``) are measured once on the same instances, into ``<results>/references/``.

The benchmarks of ``ARCHIVED`` tasks are history: their result files and reports are kept as
they were (``RollerRacer-v0``'s grid of 60 entries, docs/benchmark.md, scored by the steady
speed of one 200 s episode over its last 60 s). Needs the ``train`` and ``benchmark`` extras.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files, tasks
from roller_racer.lab.cli import UserError, output_dir, output_file, parse_dataclass
from roller_racer.sections import fill

#: where the benchmarks' result files go (``<RESULTS>/<task id>/<entry>/seed_<s>.json``)
RESULTS = Path("training/benchmark")
#: the statistics' names in the report's tables
LABELS = {
    "median": "median",
    "p10": "10th percentile",
    "worst": "worst",
    "cvar10": "CVaR 10%",
    "mean": "mean",
    "success": "share reached",
    "drift_median": "drift, rad/min",
    "table_ii": "Table II",
}


def record(task: str) -> tasks.Task:
    """The record of a task that has a benchmark grid (a UserError otherwise)."""
    try:
        rec = tasks.get(task)
    except ValueError as e:
        raise UserError(str(e)) from None
    if not rec.grid or rec.score is None:
        raise UserError(f"{task} has no benchmark grid in its record (roller_racer.tasks)")
    return rec


def results_dir(task: str) -> Path:
    """The default folder of the task's result files."""
    return RESULTS / task


def report_path(task: str) -> Path:
    """The default report: ``docs/benchmark-<name>.md``, the name the id's without
    ``RollerRacer``, lower case, and its version where it is not 0
    (``docs/benchmark-prototype-v1.md``)."""
    rec = tasks.get(task)
    slug = rec.name.removeprefix("RollerRacer").lower() or "nominal"
    return Path("docs") / f"benchmark-{slug}{'' if rec.version == 0 else f'-v{rec.version}'}.md"


def held_out_of(task: str) -> dict[str, int]:
    """The reported instances (the record's held-out ones), as result files keep them."""
    seeds = record(task).scoring().held_out
    return {"episodes": seeds.count, "seed": seeds.first}


def target_keys(task: str) -> list[str]:
    """The record's targets as ``time_to``'s keys: ``<statistic> >= <value>``."""
    return [f"{k} >= {v:g}" for k, v in record(task).scoring().targets.items()]


def time_to(
    task: str, history: list[dict[str, Any]], block: str = "task"
) -> dict[str, dict[str, float] | None]:
    """For each target of the record, the first evaluation (of ``history``, on the selection
    instances: each evaluation's ``block``, ``task`` or ``robustness``, as the run's
    ``eval.select`` names it) whose statistic reached it: its env steps and training
    seconds; None where none did, or the evaluations do not measure the statistic."""
    targets = record(task).scoring().targets.items()
    out: dict[str, dict[str, float] | None] = {}
    for key, (stat, value) in zip(target_keys(task), targets, strict=True):
        hit = next((e for e in history if e[block].get(stat, -np.inf) >= value), None)
        out[key] = hit and {"steps": int(hit["timesteps"]), "seconds": hit["train_seconds"]}
    return out


def entry_config(task: str, entry: str, seed: int, overrides: str | None = None) -> dict[str, Any]:
    """The training config of an sb3 entry for one seed: the package's
    ``configs/<config>`` with the record's ``train_set``, the entry's interval and overrides,
    and ``overrides`` (train's --set), in that order."""
    from roller_racer.lab import agents
    from roller_racer.lab.train import Args as TrainArgs
    from roller_racer.lab.train import load_config

    rec = record(task)
    e = rec.grid[entry]
    if e.kind != "sb3":
        raise ValueError(f"{entry} is a {e.kind} entry: it has no training config")
    sets = [rec.train_set, f"eval.every={e.every}", e.overrides, overrides]
    path = agents.CONFIGS / e.config
    algo = agents.read_config("", str(path))["algo"]
    args = TrainArgs(algo=algo, config=str(path), seed=seed, set=",".join(x for x in sets if x))
    cfg = load_config(args)
    cfg["config_file"] = f"roller_racer/configs/{e.config}"  # the package's, wherever it is
    return cfg


def held_out(task: str, policy: Any, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """A policy on the reported instances: per instance its score and what the task's kind
    adds (a drive task: the heading's drift, rad/min; a goal task: reached, the distance,
    the bearing (deg) and the seconds taken), and their summary (``task_score.summary``)."""
    from roller_racer.lab.task_score import summary, task_scores

    where = held_out_of(task)
    res = task_scores(policy, task, where["episodes"], where["seed"], env_kwargs)
    out: dict[str, Any] = {"held_out": where, "scores": res["score"].tolist()}
    nominal = {}
    if "table_ii" in record(task).scoring().targets:  # the vehicle the others are drawn around
        one = task_scores(policy, task, 1, 0, env_kwargs, overrides={"domain_randomization": 0.0})
        nominal = {"table_ii": float(one["score"][0])}
    if record(task).goal:
        out |= {
            "success": res["success"].astype(bool).tolist(),
            "distance": res["distance"].tolist(),
            "bearing_deg": res["bearing"].tolist(),
            "seconds": [None if np.isnan(s) else float(s) for s in res["seconds"]],
        }
    else:
        out["drifts"] = res["drift"].tolist()
    return out | {"summary": summary(res) | nominal}


def run_one(
    entry: str,
    seed: int,
    results: str,
    runs_dir: str,
    overrides: str | None,
    task: str | tasks.Task,
) -> Path:
    """Trains one (entry, seed) of the task's grid, scores it on the reported instances and
    writes its result file; returns the path. ``task``: the id, or the record itself, which
    a process that does not have it (a pool's, a Ray worker's: the task was registered in
    the driver) registers first."""
    import torch

    if isinstance(task, tasks.Task):
        if task.id not in (t.id for t in tasks.all()):
            tasks.register(task)
        task = task.id

    from roller_racer.lab import agents
    from roller_racer.lab.grid import machine
    from roller_racer.lab.train import _check_config, train

    torch.set_num_threads(1)
    e = record(task).grid[entry]
    run_dir = Path(runs_dir) / entry / f"seed_{seed}"
    result: dict[str, Any] = {
        "env": task,
        "backend": "sb3",  # (an sb3 entry's: its config's backend, below)
        "entry": entry,
        "kind": e.kind,
        "seed": seed,
        "entry_overrides": e.overrides or None,
        "machine": machine(),
        "jobs": int(os.environ.get("ROLLER_RACER_BENCHMARK_JOBS", "1")),
        "run_dir": str(run_dir),
    }
    if e.kind == "teacher":
        import json

        from roller_racer.lab import teacher

        if not (run_dir / "training.json").is_file():  # a finished agent is scored as it is
            teacher.main([str(run_dir), "--seed", str(seed), *e.overrides.split()])
        report = json.loads((run_dir / "training.json").read_text())
        result |= {
            "algo": teacher.ALGO,
            "budget": int(report["teacher_curve"][-1]["episodes"]),
            "train_seconds": report["seconds"],
            "time_to": {k: None for k in target_keys(task)},  # no evaluations
        }
        policy, measured = agents.load(run_dir)[:2]
    else:
        from roller_racer.lab import resume

        cfg = entry_config(task, entry, seed, overrides)
        env_kwargs = _check_config(cfg)
        _check_runs_on(task, entry, cfg)
        # a run of this entry that a kill cut off resumes from its last resume point
        m = train(cfg, env_kwargs, run_dir, seed, resume_from=resume.cut_off(run_dir, cfg))
        history = m["evaluations"][:-1]  # the last is the final evaluation of the last model
        result |= {
            "backend": m["backend"],
            "algo": cfg["algo"],
            "config": e.config,
            "overrides": overrides,
            "budget": int(cfg["total_timesteps"]),
            "train_seconds": m["train_seconds"],
            "eval_seconds": m["timing"]["eval_seconds"],
            # where the training seconds went: the env, the learner, the evaluations
            "timing": m["timing"],
            "selection": {"stat": cfg["eval"]["select"], "best": m["best_score"]},
            "time_to": time_to(task, history, cfg["eval"]["select"].partition(".")[0]),
            "evaluations": history,
            "hyperparams": cfg.get("hyperparams"),
        }
        policy, measured = agents.load(run_dir, "best")[:2]
    t0 = time.perf_counter()
    result |= held_out(task, policy, measured) | {"score_seconds": time.perf_counter() - t0}
    path = Path(results) / entry / f"seed_{seed}.json"
    files.write_json(path, result)  # a file is there only once the run has finished
    return path


def reference_policy(
    source: str, root: Path, task: str | None = None
) -> tuple[Any, dict[str, Any], str] | None:
    """A reference row's policy, the env keywords it is driven with and its backend: a gait
    (``nominal_stroke``: Table II's best stroke, open loop; ``own_stroke``: each reported
    episode's vehicle's own best stroke, open loop, for a drive ``task``; ``goal_stroke``:
    the goal task's reference controller) or a committed agent's folder; None where the
    folder is not there."""
    from roller_racer import analysis
    from roller_racer.gaits import StrokeGait

    velocity = {"action_mode": "velocity"}
    if source == "nominal_stroke":
        s = analysis.optimal_stroke()
        return StrokeGait(s["amplitude"], s["rate"], s["accel"]), velocity, "reference"
    if source == "own_stroke":
        if task is None or record(task).goal:
            raise ValueError("own_stroke is a reference of a drive task's episodes")
        return _own_strokes(task), velocity, "reference"
    if source == "goal_stroke":
        from roller_racer import GoalStroke

        return GoalStroke.from_analysis(), {}, "reference"
    if not (root / source).is_dir():
        return None
    from roller_racer.lab import agents

    policy, env_kwargs = agents.load(root / source)[:2]
    return policy, env_kwargs, "sb3"


def _own_strokes(task: str) -> Any:
    """The best stroke of each reported episode's vehicle (the one the task's reset of that
    seed draws, redrawn ones as redrawn), as one batched open-loop gait."""
    from roller_racer import RollerRacerVectorEnv, analysis
    from roller_racer.gaits import StrokeGait
    from roller_racer.lab.task_score import task_kwargs

    where = held_out_of(task)
    kw = task_kwargs(task, {"action_mode": "velocity"})
    env = RollerRacerVectorEnv(where["episodes"], max_episode_steps=None, **kw)
    env.reset(seed=where["seed"])
    best = analysis.best_strokes([env.env_params(i) for i in range(env.num_envs)], kw)
    return StrokeGait(
        np.array([b["amplitude"] for b in best]),
        np.array([b["rate"] for b in best]),
        best[0]["accel"],
        env.dt,
        env.limits,
        "velocity",
    )


def measure_references(task: str, results: Path, root: Path = Path(".")) -> list[Path]:
    """Measures the reference rows that have no result file yet (an agent's folder that is
    not there is left out, with a line); returns the files written."""
    import torch

    from roller_racer.lab.grid import machine, reference_path, references

    torch.set_num_threads(1)
    written = []
    for name, source in references(task).items():
        path = reference_path(results, name)
        if path.is_file():
            continue
        made = reference_policy(source, root, task)
        if made is None:
            print(f"reference {name}: no {root / source}, left out", flush=True)
            continue
        policy, env_kwargs, backend = made
        t0 = time.perf_counter()
        data = {
            "env": task,
            "backend": backend,
            "reference": name,
            "source": source,
            "controller": repr(policy) if backend == "reference" else None,
            "env_kwargs": env_kwargs,
            **held_out(task, policy, env_kwargs),
            "machine": machine(),
            "score_seconds": time.perf_counter() - t0,
        }
        files.write_json(path, data)
        s = data["summary"]
        stats = record(task).scoring().statistics
        print(f"reference {name}: " + ", ".join(f"{k} {s[k]:.3f}" for k in stats))
        written.append(path)
    return written


def meets(task: str, run: dict[str, Any], reference_median: float | None = None) -> bool:
    """Whether a run meets every target of the record and, where the record names a
    reference to beat (``Score.beat``), has a median above ``reference_median``, that
    reference row's (a run compared with no measured row does not meet it)."""
    score = record(task).scoring()
    if score.beat is not None and (reference_median is None or run["summary"]["median"]
                                   <= reference_median):  # fmt: skip
        return False
    return all(run["summary"][k] >= v for k, v in score.targets.items())


def summarise(
    task: str,
    runs: list[dict[str, Any]],
    reps: int = 2000,
    reference_median: float | None = None,
) -> dict[str, Any]:
    """The aggregate figures of one entry's runs: the IQM of the (runs x instances) scores
    and its interval, the median over the seeds of each statistic (``median_<stat>``), the
    seeds that meet the targets, and the training seconds to the first target."""
    from rliable import library as rly

    from roller_racer.lab.grid import bootstrap_seed, iqm

    x = np.array([r["scores"] for r in runs], dtype=float)
    with bootstrap_seed():
        est, ci = rly.get_interval_estimates({"x": x}, lambda s: np.array([iqm(s)]), reps=reps)
    first = target_keys(task)[0]
    t = [r["time_to"][first]["seconds"] for r in runs if (r.get("time_to") or {}).get(first)]
    out: dict[str, Any] = {
        "seeds": len(runs),
        "budget": runs[0].get("budget"),
        "iqm": float(est["x"][0]),
        "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
    }
    for k in (*record(task).scoring().statistics, *_extra(task)):
        out[f"median_{k}"] = float(np.median([r["summary"][k] for r in runs]))
    return out | {
        "worst_seed_median": float(np.min([r["summary"]["median"] for r in runs])),
        "meet_targets": sum(meets(task, r, reference_median) for r in runs),
        "median_train_seconds": float(np.median([r["train_seconds"] for r in runs])),
        "median_seconds_to_target": float(np.median(t)) if len(t) > len(runs) / 2 else None,
        "reached_target": len(t),
    }


def _extra(task: str) -> tuple[str, ...]:
    """The summary's figures a drive task adds to the record's statistics: the median
    drift, and the score on Table II where the record has a target for it."""
    if record(task).goal:
        return ()
    return (
        "drift_median",
        *(("table_ii",) if "table_ii" in record(task).scoring().targets else ()),
    )


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def write_report(task: str, results: Path, report: Path) -> dict[str, Any]:
    """The tables and the plot of the task's report from the result files, into its marked
    sections ``benchmark-<name>-table``, ``-references``, ``-plots`` and ``-runs`` (the
    default report's name, ``report_path``; the prose around them is written by hand and
    kept)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roller_racer.lab import grid

    data = grid.load_results(results, record(task).grid)
    refs = grid.load_references(results, record(task).references)
    if not data and not refs:
        raise UserError(f"no results under {results}")
    figs = report.with_suffix("")
    figs.mkdir(parents=True, exist_ok=True)
    score = record(task).scoring()
    beat = next((r["summary"]["median"] for r in refs if r["reference"] == score.beat), None)
    summary = {e: summarise(task, runs, reference_median=beat) for e, runs in data.items()}
    stats, extra = score.statistics, _extra(task)
    # every instance's score against a figure of it: a goal's bearing, a drive's drift
    key, label, symlog = (
        ("bearing_deg", "goal bearing from the start heading (deg)", False)
        if record(task).goal
        else ("drifts", "|heading drift| over the scored part (rad/min)", True)
    )
    targets = score.targets

    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for i, (e, runs) in enumerate(data.items()):
        xs = np.concatenate([np.asarray(r[key], dtype=float) for r in runs])
        sc = np.concatenate([r["scores"] for r in runs])
        xs = np.abs(xs) if symlog else xs
        ax.scatter(xs, sc, s=6, color=f"C{i}", alpha=0.6, label=f"{e} ({len(runs)} seeds)")
    for j, ref in enumerate(refs):
        xs = np.asarray(ref[key], dtype=float)
        xs = np.abs(xs) if symlog else xs
        ax.scatter(xs, ref["scores"], s=8, marker="x", color=f"C{j + len(data)}",
                   label=ref["reference"])  # fmt: skip
    if "median" in targets:
        ax.axhline(targets["median"], color="k", lw=0.8, ls=":")
    if symlog:
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlim(left=0.0)
    ax.set_xlabel(label)
    ax.set_ylabel(f"score (info[{record(task).scoring().key!r}] at the end)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.save(figs / "scores.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    machines = sorted(
        {
            r["machine"]["cpu"]
            + (f" ({r['machine']['cpu_id']})" if r["machine"].get("cpu_id") else "")
            + f", {r['machine']['cores']} cores"
            for rs in data.values()
            for r in rs
        }
    )
    names = [LABELS.get(k, k) for k in (*stats, *extra)]
    aim = "; ".join(f"{LABELS.get(k, k)} >= {v:g}" for k, v in targets.items())
    aim += f"; a median above {score.beat}'s" if score.beat else ""
    table = [
        "| entry | seeds | budget | IQM [95% CI] | "
        + " | ".join(f"{n} (median of the seeds')" for n in names)
        + f" | worst seed's median | seeds meeting the targets ({aim}) |"
        " training s, evaluations included (median) |"
        " training s to the first target on the selection instances (median) |",
        "|---|---:|---:|---|" + "---:|" * (len(names) + 4),
    ]
    for e, s in summary.items():
        cells = [f"{s[f'median_{k}']:.3f}" for k in (*stats, *extra)]
        table.append(
            f"| {e} | {s['seeds']} | {_fmt(s['budget'], ',')} | {s['iqm']:.3f} "
            f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {' | '.join(cells)} | "
            f"{s['worst_seed_median']:.3f} | {s['meet_targets']} of {s['seeds']} | "
            f"{s['median_train_seconds']:.0f} | "
            f"{_fmt(s['median_seconds_to_target'], '.0f')} ({s['reached_target']} reached) |"
        )
    table += ["", f"Machine: {'; '.join(machines) or '-'}."]
    references = [
        "| reference | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for ref in refs:
        cells = [f"{ref['summary'][k]:.3f}" for k in (*stats, *extra)]
        references.append(f"| {ref['reference']} | {' | '.join(cells)} |")
    goal = record(task).goal
    behind = [" behind (>= 135 deg): reached; median |"] if goal else []
    runs_table = [
        "| entry | seed | "
        + " | ".join(names)
        + " |"
        + "".join(behind)
        + " training s (evaluations included) |",
        "|---|---:|" + "---:|" * (len(names) + len(behind) + 1),
    ]
    for e, runs in data.items():
        for r in runs:
            cells = [f"{r['summary'][k]:.3f}" for k in (*stats, *extra)]
            if goal:  # the goals behind the start heading, the hardest to reach
                back = np.abs(np.array(r["bearing_deg"])) >= 135
                won, sc = np.array(r["success"], dtype=bool), np.array(r["scores"])
                cells.append(f"{won[back].mean():.3f}; {np.median(sc[back]):.3f}")
            runs_table.append(
                f"| {e} | {r['seed']} | {' | '.join(cells)} | {r['train_seconds']:.0f} |"
            )
    plots = [f"![every score against {label}]({figs.name}/scores.png)"]
    text = report.read_text() if report.is_file() else f"# Benchmark on {task}\n"
    for mark, body in (
        ("table", table),
        ("references", references),
        ("plots", plots),
        ("runs", runs_table),
    ):
        text = fill(text, f"{report_path(task).stem}-{mark}", "\n".join(body), append=True)
    files.write_text(report, text)
    print(f"wrote {report} and {figs}/scores.png")
    return summary


def _check_runs_on(task: str, entry: str, cfg: dict[str, Any]) -> None:
    """A UserError unless an entry's config trains on the task and its agent runs on it
    exactly as registered (``tasks.check_agent``: a run never adds keywords to the task it
    is scored on)."""
    from roller_racer.lab import agents

    if agents.env_id_of(cfg) != task:
        raise UserError(f"entry {entry} trains on {agents.env_id_of(cfg)}, not on {task}")
    try:
        tasks.check_agent(task, agents.env_kwargs_of(cfg), f"entry {entry}")
    except ValueError as err:
        raise UserError(str(err)) from None


def check_entries(task: str, entries: list[str], overrides: str | None) -> None:
    """A UserError unless every sb3 entry's config loads, builds and trains on the task as
    registered (``_check_runs_on``), before any run."""
    from roller_racer.lab.train import _check_config

    grid = record(task).grid
    for e in entries:
        if grid[e].kind == "sb3":
            cfg = entry_config(task, e, 0, overrides)
            _check_config(cfg)
            _check_runs_on(task, e, cfg)
        elif overrides:
            raise UserError(f"--set applies to the sb3 entries only, and {e} is {grid[e].kind}")


def run_grid(
    task: str,
    entries: list[str],
    seeds: list[int] | None,
    results: Path,
    runs_dir: str,
    overrides: str | None,
    commit: bool,
    jobs: int,
    ray_address: str | None = None,
) -> None:
    """Runs the runs of ``entries`` (each its own seeds from 0, or ``seeds``) that have no
    result file, seed by seed (a grid cut off covers every entry), ``jobs`` at a time or on
    the Ray cluster at ``ray_address`` (``grid.run_grid``), each reported as it finishes and,
    with ``commit``, its result file committed."""
    from roller_racer.lab import grid

    todo: list[tuple[str, int]] = []
    for e in entries:
        mine = seeds if seeds is not None else list(range(record(task).grid[e].seeds))
        have = [s for s in mine if (results / e / f"seed_{s}.json").is_file()]
        todo += [(e, s) for s in mine if s not in have]
        print(f"{e}: {len(have)} of {len(mine)} seeds done", flush=True)
    todo.sort(key=lambda es: es[1])
    os.environ["ROLLER_RACER_BENCHMARK_JOBS"] = str(jobs)
    t0 = time.perf_counter()

    def done(e: str, s: int, path: Path) -> None:
        print(f"[benchmark] {task} {e} seed {s} done -> {path}", flush=True)
        if commit:
            grid.commit(path, f"benchmark {task}: {e} seed {s}")

    rest = (runs_dir, overrides, record(task))  # the record: for a task registered here
    grid.run_grid(todo, run_one, rest, results, jobs, done, ray_address)
    print(f"{len(todo)} runs in {time.perf_counter() - t0:.0f} s", flush=True)


def _seeds(text: str) -> list[int]:
    """Seeds as ``0-4`` or ``0,2,5``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise UserError(f"--seeds: expected seeds like 0-4 or 0,2,5, got {text!r}") from None
    if any(s < 0 for s in out):
        raise UserError(f"--seeds must be >= 0, got {text!r}")
    return out


@dataclass
class Args:
    task: str = "RollerRacer-v1"
    """the task: a registered id whose record has a grid"""
    algos: str | None = None
    """comma-separated entries of the task's grid (default: all of them that the installed
    extras run)"""
    seeds: str | None = None
    """seeds like 0-4 or 0,2,5 (default: each entry's own count from 0)"""
    jobs: int = 1
    """runs at a time (one core each)"""
    ray_address: str | None = None
    """a Ray cluster (ADDRESS as `ray start` printed it, or auto): each run a Ray task with one
    CPU, as many at once as the cluster has CPUs; this process writes and commits the result
    files as they come"""
    results: str | None = None
    """where the result files go (<results>/<entry>/seed_<s>.json; default:
    training/benchmark/<task>)"""
    runs_dir: str | None = None
    """where the runs (models, logs) go (default: runs/benchmark/<task>)"""
    report: str | None = None
    """the report written at the end (default: docs/benchmark-<name>[-v<version>].md:
    docs/benchmark-nominal-v1.md, docs/benchmark-goal-v1.md)"""
    report_only: bool = False
    """only write the report from the result files"""
    commit: bool = False
    """git-commit each result file as it is written"""
    set: str | None = None
    """override config entries of every sb3 run, as train's --set (recorded in the results)"""
    references: bool = True
    """measure the reference rows that have no result file"""


#: the tasks whose benchmarks are history (their results and reports are kept as they
#: were) -> where a user goes instead
ARCHIVED = {
    "RollerRacer-v0": (
        "docs/benchmark.md and docs/benchmark-backends.md (RollerRacer-v0 is not scored: one "
        "200 s episode's steady speed over its last 60 s); the nominal grid runs on "
        "RollerRacer-v1, scored by its info['score']"
    ),
    "RollerRacerRandom-v0": (
        "docs/benchmark-random.md; its per-step entries run on "
        "RollerRacerRandomSteadyAxis-v0 and its teacher entries on RollerRacerRandom-v1"
    ),
}


def benchmarked() -> list[str]:
    """Every task ``--task`` takes: each record with a grid."""
    return [t.id for t in tasks.all() if t.grid and t.score is not None]


def _runnable(task: str, entries: list[str]) -> list[str]:
    """The entries of a whole grid that the installed extras run (an SBX entry needs sbx),
    each left out said in a line."""
    import importlib.util

    if importlib.util.find_spec("sbx") is not None:
        return entries
    skipped = [e for e in entries if "backend=sbx" in record(task).grid[e].overrides]
    if skipped:
        print(f"{', '.join(skipped)}: skipped (the sbx extra is not here)", flush=True)
    return [e for e in entries if e not in skipped]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_dataclass(Args, argv, __doc__, command="benchmark")
    task = args.task
    if task in ARCHIVED:
        raise UserError(f"{task}'s benchmark is history, kept as it was: {ARCHIVED[task]}")
    if task not in benchmarked():
        raise UserError(f"--task must be one of {', '.join(benchmarked())}, got {task!r}")
    grid = record(task).grid
    if args.ray_address and not args.report_only:
        from roller_racer.lab.grid import check_ray_address

        check_ray_address(args.ray_address)
    entries = [a.strip() for a in (args.algos or ",".join(grid)).split(",") if a.strip()]
    unknown = [e for e in entries if e not in grid]
    if unknown:
        raise UserError(
            f"--algos: unknown {', '.join(unknown)} (the grid of {task}: {', '.join(grid)})"
        )
    if args.algos is None and not args.report_only:
        entries = _runnable(task, entries)
    chosen = _seeds(args.seeds) if args.seeds else None
    results = Path(args.results or results_dir(task))
    runs_dir = args.runs_dir or f"runs/benchmark/{task}"
    report = Path(args.report or report_path(task))
    if not args.report_only:
        output_dir(results, "--results")
        output_dir(runs_dir, "--runs-dir")
    output_file(report, "--report")
    if args.report_only:
        return write_report(task, results, report)
    check_entries(task, entries, args.set)
    from roller_racer.lab.grid import commit

    # one benchmark at a time writes a results folder (its result files, its commits)
    with files.FolderLock(results, "the benchmark's results folder"):
        if args.references:
            for path in measure_references(task, results):
                if args.commit:
                    commit(path, f"benchmark {task}: reference {path.stem}")
        run_grid(
            task, entries, chosen, results, runs_dir, args.set, args.commit, args.jobs,
            args.ray_address,
        )  # fmt: skip
    return write_report(task, results, report)
