"""The benchmark on ``RollerRacerRandom-v0``: every algorithm, many seeds, scored on held-out
vehicles, each against its own bound.

    roller-racer benchmark --task RollerRacerRandom-v0                 (the grid, resuming)
    roller-racer benchmark --task RollerRacerRandom-v0 --algos ppo,sac --seeds 0-4 --commit
    roller-racer benchmark --task RollerRacerRandom-v0 --report-only

**The entries** (``GRID``) are of three kinds:

- ``sb3``: an algorithm of ``roller-racer train`` with its package config and ``TASK_SET``,
  the changes every entry makes for the task: the task's env id (a vehicle within +-10% of
  Table II drawn at each reset, 100 s training episodes), each env's reward over its own
  vehicle's bound (``reward_per_bound``), the reward's axis a 20 s mean of the heading, and
  every evaluation on 32 selection vehicles (reset seeds 100000.., 200 s from rest, the last
  60 s), the best model kept by the 10th percentile of their scores. This is the setting
  of the best PPO before the teacher (``training/configs/ppo_random.yaml``, docs/tasks.md).
- ``teacher``: ``roller-racer teacher`` (a PPO teacher on the vehicle's parameters, its
  student on the observations), with the entry's flags; it keeps its last model, so no
  vehicles select it.
- ``ablation``: a variant of the teacher entry's agent of the same seed (``teacher.from_rest``,
  ``teacher.clipped_student``); it runs after that entry's run of its seed.

**The score** of a run is that of the task, measured as ``roller-racer robustness``
measures it, on vehicles no run trains or is selected on: the 64 reported vehicles (reset
seeds 0..63, the 58 with a forward stroke; the task draws the other six again), each driven
300 s from rest and scored by its forward progress over the last 100 s over its own bound.
Each result file keeps the 58 scores, their summary (median, 10th percentile, ...), the
score on Table II, and the run's evaluations on the selection vehicles (the time to 0.95 is
the first evaluation whose median there reached 0.95, in training seconds).

The report (``docs/benchmark-random.md``, plots in ``docs/benchmark-random/``) aggregates
with rliable, the vehicles as its tasks: the IQM of the (runs x vehicles) scores with a 95%
stratified-bootstrap interval (runs resampled within each vehicle), beside the medians over
the seeds of each run's median and 10th percentile, and how many seeds meet issue #27's
targets (median >= 0.98, 10th percentile >= 0.95, Table II >= 0.99). The reference rows
(``REFERENCES``: the adaptive stroke, the agents of the nominal task, the vehicles' own best
strokes) are measured once on the same vehicles, into ``<results>/references/``.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files, tasks
from roller_racer.lab.cli import UserError
from roller_racer.lab.grid import references
from roller_racer.sections import fill
from roller_racer.tasks import EPISODE_SECONDS, TAIL_SECONDS

#: the task of this grid
TASK = "RollerRacerRandom-v0"
#: the id its per-step entries' committed agents run on as registered (the task with their
#: ``env.heading_tau=20``; ``training/agents/<algo>/<AGENT_TASK>_1``)
AGENT_TASK = "RollerRacerRandomSteadyAxis-v0"
#: where its result files go (``<RESULTS>/<entry>/seed_<s>.json``)
RESULTS = Path("training/benchmark") / TASK
REPORT = Path("docs/benchmark-random.md")
#: the task's record in the registry
RECORD = tasks.get(TASK)
#: what every sb3 entry's config changes for the task (train's --set): the record's
TASK_SET = RECORD.train_set
#: The entries: name -> (kind, config of configs/ or the teacher entry an ablation varies,
#: number of seeds, evaluation interval in env steps (sb3), config overrides as train's --set).
GRID: dict[str, tuple[str, str, int, int, str]] = {
    "ppo": (
        "sb3",
        "ppo.yaml",
        5,
        25_000,
        "num_envs=16,hyperparams.n_steps=512,total_timesteps=600000",
    ),
    "a2c": ("sb3", "a2c.yaml", 5, 25_000, ""),
    "sac": ("sb3", "sac.yaml", 5, 20_000, "total_timesteps=300000"),
    "td3": ("sb3", "td3.yaml", 5, 20_000, ""),
    "tqc": ("sb3", "tqc.yaml", 5, 20_000, "total_timesteps=300000"),
    "crossq": ("sb3", "crossq.yaml", 5, 20_000, "total_timesteps=300000"),
    "ppo_lstm": ("sb3", "ppo_lstm.yaml", 5, 25_000, "total_timesteps=600000"),
    "ppo_teacher_student": ("teacher", "", 5, 0, ""),
    # the teacher's advantages over its critic's expected reward (teacher --relative): each
    # vehicle weighs by its relative gain, as in the score, not by its gain in m/s
    "teacher_relative": ("teacher", "", 3, 0, "--relative"),
    # the waisted stroke as the action (teacher --waist): the shape of the slow vehicles'
    # fastest gaits, of which the stroke is one
    "teacher_waist": ("teacher", "", 5, 0, "--waist"),
    # the teacher driven from rest with each vehicle's parameters (privileged)
    "teacher_from_rest": ("ablation", "ppo_teacher_student", 5, 0, ""),
    # the student fitted to the clipped strokes instead of the teacher's unclipped actions
    "student_clipped_targets": ("ablation", "ppo_teacher_student", 5, 0, ""),
}
#: the held-out vehicles (the record's), as ``roller-racer robustness`` reports them
HELD_OUT: dict[str, Any] = {
    "spread": RECORD.kwargs["domain_randomization"],
    "vehicles": RECORD.scoring().held_out.count,
    "seed": RECORD.scoring().held_out.first,
    "seconds": EPISODE_SECONDS,
    "tail": TAIL_SECONDS,
    "min_bound": RECORD.kwargs["min_bound"],
}


def table_ii_only() -> dict[str, Any]:
    """HELD_OUT (as it is now: the tests shorten it) on the Table II vehicle alone."""
    return {**HELD_OUT, "spread": 0.0, "vehicles": 1}


#: the record's targets for a run (issue #27's): median, 10th percentile, Table II
TARGETS = dict(RECORD.scoring().targets)
#: Reference rows (the record's): name -> the agent's folder, or a hand-made gait of
#: ``robustness.GAITS``; measured once, on the held-out vehicles.
REFERENCES: dict[str, str] = references(TASK)


def entry_config(entry: str, seed: int, overrides: str | None = None) -> dict[str, Any]:
    """The training config of an sb3 entry for one seed (``overrides`` as train's --set)."""
    from roller_racer.lab import agents
    from roller_racer.lab.train import Args as TrainArgs
    from roller_racer.lab.train import load_config

    kind, config, _, every, own = GRID[entry]
    if kind != "sb3":
        raise ValueError(f"{entry} is not an sb3 entry")
    cfg_path = agents.CONFIGS / config
    algo = agents.read_config("", str(cfg_path))["algo"]
    sets = [TASK_SET, f"eval.every={every}", own, overrides or ""]
    cfg = load_config(
        TrainArgs(algo=algo, config=str(cfg_path), seed=seed, set=",".join(s for s in sets if s))
    )
    cfg["config_file"] = f"roller_racer/configs/{config}"  # the package's, wherever it is
    return cfg


def check_entries(entries: list[str], overrides: str | None) -> None:
    """Every sb3 entry's config loads and builds (a UserError otherwise), before any run."""
    from roller_racer.lab.train import _check_config

    for e in entries:
        if GRID[e][0] == "sb3":
            _check_config(entry_config(e, 0, overrides))
        elif overrides:
            raise UserError(f"--set applies to the sb3 entries only, and {e} is {GRID[e][0]}")


def held_out_scores(
    policy: Any, env_kwargs: dict[str, Any], nominal: Any | None = None
) -> dict[str, Any]:
    """A policy's scores on the held-out vehicles and on Table II (``robustness.evaluate``;
    ``nominal``: the policy to drive on Table II, default ``policy``)."""
    from roller_racer.lab import robustness

    res = robustness.evaluate({"agent": policy}, env_kwargs=env_kwargs, gaits=False, **HELD_OUT)
    table_ii = robustness.evaluate(
        {"agent": policy if nominal is None else nominal},
        env_kwargs=env_kwargs,
        gaits=False,
        **table_ii_only(),
    )
    return scores_record(res, table_ii)


def scores_record(
    res: dict[str, Any], table_ii: dict[str, Any], key: str = "agent"
) -> dict[str, Any]:
    """The held-out part of a result file from ``robustness.evaluate``'s results on the
    held-out vehicles and on Table II: policy ``key``'s score on each forward vehicle, their
    summary and the score on Table II."""
    rows = [r for r in res["table"] if r["forward"]]
    return {
        "held_out": dict(HELD_OUT) | {"no_forward": res["no_forward"]},
        "vehicles": [r["vehicle"] for r in rows],
        "scores": [r[key]["score"] for r in rows],
        "summary": res["summary"][key],
        "table_ii": table_ii["summary"][key]["median"],
    }


def run_one(
    entry: str, seed: int, results: str, runs_dir: str, overrides: str | None = None
) -> Path:
    """Trains (or, for an ablation, derives) one (entry, seed) of the grid, scores it on the
    held-out vehicles and writes its result file; returns the path."""
    import torch

    from roller_racer.lab import agents, robustness, teacher
    from roller_racer.lab.grid import machine, time_to
    from roller_racer.lab.grid import write_json as _write_json

    torch.set_num_threads(1)
    kind, config, _, _, own = GRID[entry]
    nominal = None  # the policy scored on Table II, where it is not ``policy``
    run_dir = Path(runs_dir) / entry / f"seed_{seed}"
    result: dict[str, Any] = {
        "env": TASK,
        "backend": "sb3",
        "entry": entry,
        "kind": kind,
        "seed": seed,
        "machine": machine(),
        "jobs": int(os.environ.get("ROLLER_RACER_BENCHMARK_JOBS", "1")),
        "run_dir": str(run_dir),
    }
    if kind == "sb3":
        from roller_racer.lab.train import _check_config, _check_robustness, train

        cfg = entry_config(entry, seed, overrides)
        env_kwargs = _check_config(cfg)
        m = train(cfg, env_kwargs, run_dir, seed)
        history = m["evaluations"][:-1]  # the last is the final evaluation of the last model
        result |= {
            "algo": cfg["algo"],
            "config": config,
            "entry_overrides": own or None,
            "overrides": overrides,
            "budget": int(cfg["total_timesteps"]),
            "train_seconds": m["train_seconds"],
            "eval_seconds": m["timing"]["eval_seconds"],
            "selection": dict(_check_robustness(cfg["eval"]["robustness"]) or {})
            | {"stat": cfg["eval"]["select"], "best": m["best_score"]},
            # the first evaluation whose median on the selection vehicles reached 0.95, 0.99
            "time_to": time_to(history, 1.0, lambda e: e["robustness"]["median"]),
            "evaluations": history,
            "hyperparams": cfg.get("hyperparams"),
        }
        policy, measured = agents.load(run_dir, "best")[:2]
    elif kind == "teacher":
        if not (run_dir / "training.json").is_file():  # a finished agent is scored as it is
            teacher.main([str(run_dir), "--seed", str(seed), *own.split()])
        report = json.loads((run_dir / "training.json").read_text())
        result |= {
            "algo": teacher.ALGO,
            "entry_overrides": own or None,
            "budget": int(report["teacher_curve"][-1]["episodes"]),
            "train_seconds": report["seconds"],
            "time_to": None,
        }
        policy, measured = agents.load(run_dir)[:2]
    else:
        from stable_baselines3 import PPO

        source = Path(runs_dir) / config / f"seed_{seed}"  # the teacher entry it varies
        if not (source / "training.json").is_file():
            raise UserError(f"{entry} seed {seed} varies {source}, which is not there yet")
        _, measured, source_cfg = agents.load(source)[:3]
        spread = source_cfg["teacher"]["spread"]  # the scale of the teacher's inputs
        model = PPO.load(source / "teacher.zip", device="cpu")
        t0 = time.perf_counter()
        if entry == "teacher_from_rest":
            params = robustness.draw(
                HELD_OUT["spread"], HELD_OUT["vehicles"], HELD_OUT["seed"], measured
            )
            policy = teacher.from_rest(model, params, spread, measured)
            # built for the vehicles it drives: Table II's own
            nominal = teacher.from_rest(
                model, robustness.draw(0.0, 1, 0, measured), spread, measured
            )
        else:
            policy = teacher.clipped_student(source, model)
        result |= {
            "algo": f"{teacher.ALGO}:{entry}",
            "varies": str(source),
            "train_seconds": time.perf_counter() - t0,
            "time_to": None,
        }
    t0 = time.perf_counter()
    scores = held_out_scores(policy, measured, nominal)
    result |= scores | {"score_seconds": time.perf_counter() - t0}
    path = Path(results) / entry / f"seed_{seed}.json"
    _write_json(path, result)  # a file is there only once the run has finished
    return path


def measure_references(results: Path, root: Path = Path(".")) -> list[Path]:
    """Measures the reference rows that have no result file yet (an agent's folder that is
    not there, as outside the repository, is left out); returns the files written."""
    import torch

    from roller_racer.lab import robustness
    from roller_racer.lab.grid import machine, reference_path
    from roller_racer.lab.grid import write_json as _write_json

    torch.set_num_threads(1)
    written = []
    for name, source in REFERENCES.items():
        path = reference_path(results, name)
        if path.is_file():
            continue
        t0 = time.perf_counter()
        if source in robustness.GAITS:  # driven beside any policy: beside the adaptive stroke
            agent = root / REFERENCES["adaptive stroke (robust10_adaptive)"]
            res, _ = robustness.evaluate_agent(agent, gaits=True, **HELD_OUT)
            nominal, _ = robustness.evaluate_agent(agent, gaits=True, **table_ii_only())
            key = source
        else:
            folder = root / source
            if not folder.is_dir():
                print(f"reference {name}: no {folder}, left out", flush=True)
                continue
            res, _ = robustness.evaluate_agent(folder, gaits=False, **HELD_OUT)
            nominal, _ = robustness.evaluate_agent(folder, gaits=False, **table_ii_only())
            key = "agent"
        data = {
            "env": TASK,
            "backend": "sb3",
            "reference": name,
            "source": source,
            **scores_record(res, nominal, key),
            "machine": machine(),
            "score_seconds": time.perf_counter() - t0,
        }
        _write_json(path, data)
        s = data["summary"]
        print(
            f"reference {name}: median {s['median']:.3f}, p10 {s['p10']:.3f}, "
            f"Table II {data['table_ii']:.4f}",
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


def meets(run: dict[str, Any]) -> bool:
    """Whether a run meets issue #27's targets (``TARGETS``)."""
    s = run["summary"]
    return bool(
        s["median"] >= TARGETS["median"]
        and s["p10"] >= TARGETS["p10"]
        and run["table_ii"] >= TARGETS["table_ii"]
    )


def _matrix(runs: list[dict[str, Any]]) -> np.ndarray:
    """The scores of an entry's runs, (runs, vehicles): the same vehicles for every run."""
    vehicles = runs[0]["vehicles"]
    for r in runs:
        if r["vehicles"] != vehicles:
            raise ValueError(f"{r['entry']} seed {r['seed']} was scored on other vehicles")
    return np.array([r["scores"] for r in runs], dtype=float)


def summarise(runs: list[dict[str, Any]], reps: int = 2000) -> dict[str, Any]:
    """The aggregate figures of one entry's runs."""
    from rliable import library as rly

    from roller_racer.lab.grid import bootstrap_seed as _bootstrap_seed
    from roller_racer.lab.grid import iqm

    x = _matrix(runs)
    with _bootstrap_seed():
        est, ci = rly.get_interval_estimates({"x": x}, lambda s: np.array([iqm(s)]), reps=reps)
    medians = [r["summary"]["median"] for r in runs]
    p10s = [r["summary"]["p10"] for r in runs]
    t95 = [r["time_to"]["0.95"]["seconds"] for r in runs if (r.get("time_to") or {}).get("0.95")]
    return {
        "seeds": len(runs),
        "budget": runs[0].get("budget"),
        "iqm": float(est["x"][0]),
        "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
        "median_of_medians": float(np.median(medians)),
        "median_of_p10": float(np.median(p10s)),
        "min_p10": float(np.min(p10s)),
        "median_table_ii": float(np.median([r["table_ii"] for r in runs])),
        "meet_targets": sum(meets(r) for r in runs),
        "median_train_seconds": float(np.median([r["train_seconds"] for r in runs])),
        "median_seconds_to_0.95": float(np.median(t95)) if len(t95) > len(runs) / 2 else None,
        "reached_0.95": len(t95),
    }


def write_report(results: Path, report: Path) -> dict[str, Any]:
    """The tables and plots of docs/benchmark-random.md from the result files, into its
    marked sections (the prose around them is written by hand and kept)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly

    from roller_racer.lab.grid import bootstrap_seed as _bootstrap_seed

    data = load_results(results)
    refs = load_references(results)
    if not data and not refs:
        raise UserError(f"no results under {results}")
    figs = report.with_suffix("")
    figs.mkdir(parents=True, exist_ok=True)
    summary = {e: summarise(runs) for e, runs in data.items()}

    # performance profiles over every (run, vehicle) score, references as single runs
    taus = np.linspace(0.0, 1.05, 106)
    scores = {e: _matrix(runs) for e, runs in data.items()}
    with _bootstrap_seed():
        prof: dict[str, Any] = {}
        prof_ci: dict[str, Any] = {}
        if scores:
            prof, prof_ci = rly.create_performance_profile(scores, taus, reps=500)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for e in scores:
        ax.plot(taus, prof[e], label=e)
        ax.fill_between(taus, prof_ci[e][0], prof_ci[e][1], alpha=0.2)
    for ref in refs:
        if "RollerRacer-v0" in ref["reference"]:
            continue
        ref_scores = np.asarray(ref["scores"], dtype=float)
        ax.plot(
            taus, [(ref_scores > t).mean() for t in taus], ls="--", lw=1, label=ref["reference"]
        )
    ax.set_xlabel("score tau (forward progress over the last 100 s / the vehicle's bound)")
    ax.set_ylabel("fraction of (run, vehicle) scores > tau")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.save(figs / "profiles.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    # each run's 10th percentile and median, by entry
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, runs in enumerate(data.values()):
        p10 = [max(r["summary"]["p10"], -0.1) for r in runs]
        med = [max(r["summary"]["median"], -0.1) for r in runs]
        ax.scatter(
            [i - 0.1] * len(p10), p10, s=14, color="C0", label="10th percentile" if i == 0 else None
        )
        ax.scatter([i + 0.1] * len(med), med, s=14, color="C1", label="median" if i == 0 else None)
    ax.axhline(TARGETS["p10"], color="C0", lw=0.8, ls="--")
    ax.axhline(TARGETS["median"], color="C1", lw=0.8, ls=":")
    ax.set_xticks(range(len(data)), list(data), rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("each run's score on the held-out vehicles\n(below -0.1: at -0.1)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.save(figs / "runs.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    machines = sorted(
        {_machine_text(r) for runs in data.values() for r in runs}
        | {_machine_text(r) for r in refs}
    )

    def fmt(v: float | None, spec: str) -> str:
        return "-" if v is None else format(v, spec)

    table = [
        "| entry | kind | seeds | budget | IQM [95% CI] | median (of the seeds' medians) |"
        " 10th percentile (median; worst seed) | Table II | seeds meeting the targets |"
        " training s (median) | time to 0.95 on the selection vehicles (s) |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for e, s in summary.items():
        table.append(
            f"| {e} | {GRID[e][0]} | {s['seeds']} | {fmt(s['budget'], ',')} | {s['iqm']:.3f} "
            f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {s['median_of_medians']:.3f} | "
            f"{s['median_of_p10']:.3f}; {s['min_p10']:.3f} | {s['median_table_ii']:.4f} | "
            f"{s['meet_targets']} of {s['seeds']} | {s['median_train_seconds']:.0f} | "
            + (
                "-"
                if GRID[e][0] != "sb3"
                else f"{fmt(s['median_seconds_to_0.95'], '.0f')} ({s['reached_0.95']} reached)"
            )
            + " |"
        )
    table += ["", f"Machine: {'; '.join(machines)}."]
    references = [
        "| reference | median | 10th percentile | worst | Table II |",
        "|---|---:|---:|---:|---:|",
    ]
    for ref in refs:
        s = ref["summary"]
        references.append(
            f"| {ref['reference']} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{ref['table_ii']:.4f} |"
        )
    runs_table = [
        "| entry | seed | median | 10th percentile | worst | Table II | training s |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for e, runs in data.items():
        for r in runs:
            s = r["summary"]
            runs_table.append(
                f"| {e} | {r['seed']} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
                f"{r['table_ii']:.4f} | {r['train_seconds']:.0f} |"
            )
    name = figs.name
    plots = [
        f"![performance profiles]({name}/profiles.png)",
        "",
        f"![each run's median and 10th percentile]({name}/runs.png)",
    ]
    text = report.read_text() if report.is_file() else f"# Benchmark on {TASK}\n"
    for mark, body in (
        ("benchmark-random-table", table),
        ("benchmark-random-references", references),
        ("benchmark-random-plots", plots),
        ("benchmark-random-runs", runs_table),
    ):
        text = fill(text, mark, "\n".join(body), append=True)
    files.write_text(report, text)
    print(f"wrote {report} and {figs}/*.png")
    return summary


def _machine_text(r: dict[str, Any]) -> str:
    return f"{r['machine']['cpu']}, {r['machine']['cores']} cores"


def plan(entries: list[str], seeds: list[int] | None, results: Path) -> list[tuple[str, int]]:
    """The runs of ``entries`` (each its own seeds, or ``seeds``) that have no result file,
    seed by seed (every entry's seed 0 first, so that a grid cut off covers every entry),
    in GRID's order within a seed (an ablation after its teacher entry)."""
    todo: list[tuple[str, int]] = []
    for e in entries:
        mine = seeds if seeds is not None else list(range(GRID[e][2]))
        done = [s for s in mine if (results / e / f"seed_{s}.json").is_file()]
        todo += [(e, s) for s in mine if s not in done]
        print(f"{e}: {len(done)} of {len(mine)} seeds done", flush=True)
    order = list(GRID)
    return sorted(todo, key=lambda es: (es[1], order.index(es[0])))


def can_start(
    entry: str, seed: int, pending: list[tuple[str, int]], running: list[tuple[str, int]]
) -> bool:
    """Whether a run may start: an ablation waits while its teacher entry's run of the same
    seed is pending or running."""
    kind, parent = GRID[entry][:2]
    return kind != "ablation" or (parent, seed) not in pending + running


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
    """Runs ``plan``'s runs, ``jobs`` at a time or on the Ray cluster at ``ray_address``
    (``grid.run_grid``; ``can_start`` holds an ablation back), and with ``commit`` commits
    each result file as it comes."""
    from roller_racer.lab import grid

    pending = plan(entries, seeds, results)
    rest = (runs_dir, overrides)
    grid.run_task_grid(TASK, pending, run_one, rest, results, jobs, commit, ray_address, can_start)
