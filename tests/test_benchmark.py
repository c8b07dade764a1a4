"""roller-racer benchmark (``roller_racer.lab.benchmark``), one module over the tasks'
records, tested over them: a run of each task's grid selected on some instances and scored
on others, against an oracle typed in here for the task's kind (the drive tasks: the
displacement of P over the scored part, projected on the task's axis, per second, over the
bound computed here; the goal task: single envs driven goal by goal); the aggregates
against a hand-computed IQM; a small grid that resumes, commits and reports; the command's
refusals; and the committed agents of the benchmarks kept as history (their results are
kept as they were) against their runs' records. Needs the benchmark extra."""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from extras import need  # noqa: E402, I001

need("rliable")
need("sb3_contrib")

from small_tasks import small_nominal  # noqa: E402

from roller_racer import RollerRacerGoalEnv, RollerRacerVectorEnv, analysis, tasks  # noqa: E402
from roller_racer.lab import agents, benchmark, robustness, task_score  # noqa: E402

from numpy_oracle import periodic_kx, stroke  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "training" / "agents"
NOMINAL = analysis.optimal_stroke()["speed"]  # Table II's bound
STEADY, RANDOM_V1 = "RollerRacerRandomSteadyAxis-v0", "RollerRacerRandom-v1"
PROTOTYPE, GOAL = "RollerRacerPrototype-v1", "RollerRacerGoal-v1"


def tally(
    policy,
    kw: dict,
    seeds: list[int],
    steps: int,
    k0: int,
    axis: str = "mean",
    noise: float = 0.0,
    clean: int | None = None,
) -> tuple[np.ndarray, list[dict]]:
    """A drive task's score's speed, typed in from docs/tasks.md: the displacement of P from
    step ``k0`` to the end, projected on the plain mean of psi over those steps (``axis``
    "mean") or on the heading of the reset ("start"), per second; the episodes of reset
    seeds ``seeds`` in one vector env, the observations of all but the first ``clean``
    (default: one of each seed) with relative noise ``noise``; and each episode's vehicle."""
    n = len(seeds)
    env = RollerRacerVectorEnv(n, max_episode_steps=None, **kw)
    obs, _ = env.reset(seed=seeds)
    assert env.dt == 0.02  # (steps counted at the tasks' dt)
    vehicles = [env.env_params(i) for i in range(n)]
    psi0 = np.array([env.state_dict(i)["psi"] for i in range(n)])
    rng = np.random.default_rng(0)
    clean = len(set(seeds)) if clean is None else clean
    state, start, psi = None, np.ones(n, dtype=bool), np.zeros(n)
    for k in range(1, steps + 1):
        scale = 1 + noise * rng.standard_normal(obs.shape)
        scale[:clean] = 1.0
        act, state = policy.predict(
            (obs * scale).astype(np.float32), state=state, episode_start=start, deterministic=True
        )
        start[:] = False
        obs, _, terminated, _, info = env.step(np.asarray(act, dtype=np.float32))
        assert not terminated.any()
        if k == k0:
            x0, y0 = info["x"].copy(), info["y"].copy()
        elif k > k0:
            psi += [env.state_dict(i)["psi"] for i in range(n)]
    heading = psi / (steps - k0) if axis == "mean" else psi0
    d = (info["x"] - x0) * np.cos(heading) + (info["y"] - y0) * np.sin(heading)
    return d / ((steps - k0) * env.dt), vehicles


def drive_goals(policy, kw: dict, seeds: list[int], noise: float = 0.0) -> list[tuple[bool, float]]:
    """Each goal in a single env of its own, from its reset seed, until the env ends the
    episode or the task's time limit: reached, and the time score (the distance at the reset
    over the nominal bound, over the time taken; 0 where not reached), the observations
    with relative noise ``noise``."""
    steps = tasks.get(GOAL).max_episode_steps
    rng = np.random.default_rng(0)
    out = []
    for seed in seeds:
        env = RollerRacerGoalEnv(**kw)
        obs, info = env.reset(seed=seed)
        d0 = float(np.hypot(*obs["desired_goal"]))
        state, result = None, (False, 0.0)
        for k in range(1, steps + 1):
            o = {
                key: (v * (1 + noise * rng.standard_normal(v.shape)))[None]
                for key, v in obs.items()
            }
            a, state = policy.predict(o, state=state, deterministic=True)
            obs, _, term, _, info = env.step(np.asarray(a, np.float32).reshape(1))
            if term:
                # reached within the radius: the task's score, typed in from docs/tasks.md
                assert info["distance"] <= 0.5
                result = (True, d0 / NOMINAL / (k * env.dt))
                break
        out.append(result)
    return out


def waisted(vehicle: dict | None = None) -> float:
    return analysis.optimal_waisted_stroke(vehicle)["speed"]


def check_drive(task: str, r: dict, policy, kw: dict, axis: str, per_vehicle: Any) -> None:
    """The result's scores are the tally's over 20 s episodes scored from 10 s, over each
    vehicle's bound ``per_vehicle(vehicle)`` computed here; and its Table II score, where
    the record has one."""
    n = r["held_out"]["episodes"]
    kwargs = task_score.task_kwargs(task, kw)
    speed, vehicles = tally(policy, kwargs, list(range(n)), 1000, 500, axis)
    bound = np.array([per_vehicle(v) for v in vehicles])
    assert (bound >= 0.1).all()  # a randomised task drew the slow ones again
    np.testing.assert_allclose(r["scores"], speed / bound, rtol=1e-9)
    if "table_ii" in r["summary"]:
        nominal, _ = tally(policy, kwargs | {"domain_randomization": 0.0}, [0], 1000, 500, axis)
        assert r["summary"]["table_ii"] == pytest.approx(nominal[0] / waisted(), rel=1e-9)


def check_goal(task: str, r: dict, policy, kw: dict) -> None:
    """Goal by goal, the single envs'; the phase clock is the task's, not the agent's."""
    assert kw == {"action_mode": "velocity"}
    want = drive_goals(policy, kw | {"phase_clock": 0.4867}, [100_000, 100_001, 100_002])
    assert r["success"] == [w[0] for w in want]
    np.testing.assert_allclose(r["scores"], [w[1] for w in want], rtol=1e-12)


@dataclass(frozen=True)
class Case:
    """A task's run: its held-out instances (``n`` from the record's first), its settings,
    the statistic its runs select by, and the oracle of its scores."""

    n: int
    small: str
    select: str
    check: Any
    budget: int = 2048


SMALL = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"
CASES = {
    "RollerRacer-v1": Case(
        3,
        SMALL + ",eval.task.episodes=2",
        "task.median",
        lambda t, r, p, kw: check_drive(t, r, p, kw, "mean", lambda v: NOMINAL),
    ),
    STEADY: Case(
        12,
        SMALL + ",eval.robustness.vehicles=2",
        "robustness.p10",
        lambda t, r, p, kw: check_drive(t, r, p, kw, "mean", waisted),
    ),
    PROTOTYPE: Case(
        3,
        SMALL + ",eval.task.episodes=2,max_episode_steps=1000",
        "task.mean",
        lambda t, r, p, kw: check_drive(t, r, p, kw, "start", waisted),
    ),
    GOAL: Case(
        3,
        "total_timesteps=2048,num_envs=4,eval.every=1024,eval.task.episodes=2",
        "task.mean",
        check_goal,
    ),  # fmt: skip
}


def short(monkeypatch, task: str, n: int) -> None:
    """The task's record with ``n`` held-out instances and, a drive task, 20 s episodes
    scored from 10 s."""
    rec = tasks.get(task)
    score = replace(rec.scoring(), held_out=tasks.Seeds(rec.scoring().held_out.first, n))
    if rec.goal:
        monkeypatch.setitem(tasks.GOAL_TASKS, task, replace(rec, score=score))
        return
    kw = dict(rec.kwargs, score_from=10.0)
    monkeypatch.setitem(
        tasks.TASKS, task, replace(rec, kwargs=kw, max_episode_steps=1000, score=score)
    )


@pytest.mark.parametrize("task", list(CASES))
def test_a_run_is_selected_on_some_instances_and_scored_on_others(task, tmp_path, monkeypatch):
    """A short PPO run of the task's grid: its evaluations score the selection instances,
    its result holds the kept model's score on every held-out instance (the redrawn vehicles
    as redrawn), the oracle's; the report's IQM is the one of those scores computed here
    (a quarter cut at each end), and its tables carry the run. The agent trained on the task
    as registered."""
    case = CASES[task]
    short(monkeypatch, task, case.n)
    results, runs = tmp_path / "results", tmp_path / "runs"
    path = benchmark.run_one("ppo", 0, str(results), str(runs), case.small, task)
    r = json.loads(path.read_text())
    assert path == results / "ppo" / "seed_0.json"
    assert (r["env"], r["backend"], r["algo"], r["budget"]) == (task, "sb3", "ppo", case.budget)
    assert r["selection"]["stat"] == case.select
    assert [e["timesteps"] for e in r["evaluations"]] == [1024, 2048]
    first = tasks.get(task).scoring().held_out.first
    assert r["held_out"] == {"episodes": case.n, "seed": first} and len(r["scores"]) == case.n
    policy, kw, cfg = agents.load(runs / "ppo" / "seed_0", "best")[:3]
    assert agents.env_id_of(cfg) == task
    tasks.check_agent(task, kw)  # it runs on the task as registered
    case.check(task, r, policy, kw)

    report = tmp_path / "report.md"
    summary = benchmark.write_report(task, results, report)
    cut = int(0.25 * case.n)
    iqm = np.sort(r["scores"])[cut : case.n - cut].mean()
    assert summary["ppo"]["seeds"] == 1 and summary["ppo"]["iqm"] == pytest.approx(iqm)
    text = report.read_text()
    for mark in ("table", "references", "plots", "runs"):
        assert f"<!-- {benchmark.report_path(task).stem}-{mark} -->" in text
    assert "| ppo | 0 |" in text and (tmp_path / "report" / "scores.png").is_file()


@pytest.mark.parametrize(
    "old, new", [("RollerRacerPrototype-v0", PROTOTYPE), ("RollerRacerGoal-v0", GOAL)]
)
def test_a_grid_of_version_0_that_trained_with_keywords_it_lacks_is_refused(old, new):
    """The grids of version 0 (history) trained with keywords version 0 lacks (the
    prototype's reward axis, the goal task's phase clock): refused, naming version 1."""
    with pytest.raises(benchmark.UserError, match=f"runs on {new}"):
        benchmark.check_entries(old, ["ppo"], None)


def test_the_goal_tasks_reference_rows_are_measured_on_the_same_goals(tmp_path, monkeypatch):
    """The reference rows of RollerRacerGoal-v1 (its committed agents and the reference
    controller), measured once on the held-out goals: the controller's scores are those of
    single envs driven here."""
    from roller_racer import GoalStroke

    short(monkeypatch, GOAL, 3)
    written = benchmark.measure_references(GOAL, tmp_path, ROOT)
    assert len(written) == len(tasks.get(GOAL).references)
    ref = json.loads(
        (tmp_path / "references" / "reference_controller__goalstroke.json").read_text()
    )
    assert (ref["env"], ref["backend"]) == (GOAL, "reference")
    want = drive_goals(GoalStroke.from_analysis(), {}, [100_000, 100_001, 100_002])
    np.testing.assert_allclose(ref["scores"], [w[1] for w in want], rtol=1e-12)
    assert all(ref["success"])
    assert benchmark.measure_references(GOAL, tmp_path, ROOT) == []  # measured once


def test_a_teacher_entry_scores_the_agent_in_its_folder(tmp_path, monkeypatch):
    """A small teacher in the teacher entry's run folder is scored as it is (not trained
    again) on every held-out vehicle of RollerRacerRandom-v1, against the tally."""
    from roller_racer.lab import teacher

    short(monkeypatch, RANDOM_V1, 8)
    runs, results = tmp_path / "runs", tmp_path / "results"
    agent = runs / "ppo_teacher_student" / "seed_0"
    small = ["--teacher-episodes", "64", "--num-envs", "32", "--student-vehicles", "30"]
    teacher.main([str(agent), *small, "--epochs", "2"])
    stamp = (agent / "teacher.zip").stat().st_mtime_ns
    path = benchmark.run_one("ppo_teacher_student", 0, str(results), str(runs), None, RANDOM_V1)
    r = json.loads(path.read_text())
    assert (agent / "teacher.zip").stat().st_mtime_ns == stamp
    assert (r["env"], r["kind"], r["algo"], r["budget"]) == (RANDOM_V1, "teacher", teacher.ALGO, 64)
    assert r["time_to"] == {k: None for k in benchmark.target_keys(RANDOM_V1)}
    policy, kw = agents.load(agent)[:2]
    check_drive(RANDOM_V1, r, policy, kw, "mean", waisted)


def fake_run(entry: str, seed: int, scores: list[float], table_ii: float = 1.0) -> dict:
    s = robustness.summary(np.array(scores)) | {"table_ii": table_ii, "drift_median": 0.0}
    hit = {"steps": 10, "seconds": 2.0 + seed} if seed < 2 else None
    return {
        "entry": entry,
        "seed": seed,
        "budget": 100,
        "scores": scores,
        "summary": s,
        "train_seconds": 10.0 + seed,
        "time_to": {"median >= 0.98": hit, "p10 >= 0.95": None, "table_ii >= 0.99": None},
    }


def test_the_aggregates_against_a_hand_computed_iqm_over_runs_and_instances():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 1.0, (4, 10))  # four runs on ten vehicles
    x[3, :3] = -0.5  # a run that fails on three vehicles
    runs = [fake_run("ppo", i, list(x[i])) for i in range(4)]
    s = benchmark.summarise(STEADY, runs, reps=300)
    flat = np.sort(x.ravel())  # 40 scores: the IQM drops ten at each end
    assert s["iqm"] == pytest.approx(flat[10:30].mean(), abs=1e-12)
    assert s["ci"][0] <= s["iqm"] <= s["ci"][1]
    assert s["median_median"] == pytest.approx(np.median(np.median(x, axis=1)))
    p10 = [np.quantile(row, 0.1) for row in x]
    assert s["median_p10"] == pytest.approx(np.median(p10))
    assert s["worst_seed_median"] == pytest.approx(np.median(x, axis=1).min())
    # time to the first target: seeds 0 and 1 reached it, two of four is not more than half
    assert s["reached_target"] == 2 and s["median_seconds_to_target"] is None
    assert s["median_train_seconds"] == pytest.approx(11.5)
    # the targets (the record's: median 0.98, 10th percentile 0.95, Table II 0.99), each alone
    good = fake_run("x", 0, [0.99] * 9 + [0.96])
    assert benchmark.meets(STEADY, good)
    assert not benchmark.meets(STEADY, fake_run("x", 0, [0.99] * 8 + [0.94, 0.94]))  # p10
    assert not benchmark.meets(STEADY, fake_run("x", 0, [0.979] * 10))  # median
    assert not benchmark.meets(STEADY, fake_run("x", 0, [0.99] * 9 + [0.96], table_ii=0.989))
    # the interval is the same whatever drew from numpy's global random state before (rliable
    # resamples from it), and the global state goes on as if the bootstrap had not run
    np.random.seed(7)  # noqa: NPY002 (the legacy global state is what rliable draws from)
    first = np.random.random()  # noqa: NPY002
    np.random.seed(7)  # noqa: NPY002
    again = benchmark.summarise(STEADY, runs, reps=300)
    assert np.random.random() == first  # noqa: NPY002
    np.random.random(1000)  # noqa: NPY002
    assert benchmark.summarise(STEADY, runs, reps=300)["ci"] == again["ci"] == s["ci"]


@pytest.mark.parametrize(
    "limits", [None, {"phi_max": 0.6, "phid_max": 8.0, "phidd_max": 120.0}], ids=["table2", "slow"]
)
def test_the_bound_is_the_best_stroke_of_the_envs_own_limits(limits):
    """The bound of an env configuration against the solve_ivp oracle of the stroke gait
    typed in from its definition: at these limits the best stroke is the one at the joint
    and rate limits (the oracle's k_x falls when the amplitude or the rate is lowered from
    there), and the bound is its k_x; a configuration with other limits has its own bound."""
    lim = limits or {"phi_max": 0.8, "phid_max": 10.0, "phidd_max": 120.0}
    amp, rate, acc = lim["phi_max"], lim["phid_max"], lim["phidd_max"]
    corner = periodic_kx(*stroke(amp, rate, acc))["kx"]
    for lower in (
        periodic_kx(*stroke(0.95 * amp, rate, acc)),
        periodic_kx(*stroke(amp, 0.95 * rate, acc)),
    ):
        assert lower["kx"] < corner
    kwargs = {} if limits is None else {"limits": limits}
    assert analysis.bound_of(kwargs) == pytest.approx(corner, rel=1e-7)


#: a record of the nominal vehicle only a test has: 20 s episodes scored from 10 s, two
#: held-out episodes, its grid one PPO entry of 1024 steps
SMALL_ID = "RollerRacerSmall-v0"


@pytest.fixture
def small_task():
    small = small_nominal(
        SMALL_ID,
        references={"Table II's best stroke": "nominal_stroke"},
        grid={
            "ppo": tasks.Entry(
                "ppo.yaml",
                2,
                512,
                "total_timesteps=1024,num_envs=2,hyperparams.n_steps=256,"
                "hyperparams.batch_size=64,eval.seconds=4,eval.tail=2",
            )
        },  # fmt: skip
    )
    tasks.register(small)
    yield small
    tasks.unregister(SMALL_ID)


def test_a_small_grid_resumes_commits_and_reports(small_task, tmp_path):
    """The command on a grid of two runs (each in a process of its own, which registers the
    record it is given): both result files, each committed alone; the reference row; a lost
    result run again, alone, the others kept; the report rewritten from the files keeps
    what a person wrote outside its marked sections, in its place."""
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    for k, v in (("user.email", "t@t"), ("user.name", "t")):
        subprocess.run(["git", "-C", str(tmp_path), "config", k, v], check=True)
    results, report = tmp_path / "results", tmp_path / "docs" / "small.md"
    argv = ["--task", SMALL_ID, "--results", str(results), "--runs-dir", str(tmp_path / "runs")]
    argv += ["--report", str(report)]
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        summary = benchmark.main([*argv, "--commit"])
        files = sorted(results.glob("ppo/seed_*.json"))
        assert [f.name for f in files] == ["seed_0.json", "seed_1.json"]
        log = subprocess.run(["git", "log", "--format=%s"], capture_output=True, text=True)
        assert sorted(log.stdout.split("\n")[:-1]) == [
            f"benchmark {SMALL_ID}: ppo seed 0",
            f"benchmark {SMALL_ID}: ppo seed 1",
            f"benchmark {SMALL_ID}: reference table_ii_s_best_stroke",
        ]
        r = json.loads(files[0].read_text())
        assert (r["env"], r["backend"], r["budget"]) == (SMALL_ID, "sb3", 1024)
        assert [e["timesteps"] for e in r["evaluations"]] == [512, 1024]
        assert summary["ppo"]["seeds"] == 2
        scores = [json.loads(f.read_text())["summary"]["median"] for f in files]
        assert summary["ppo"]["median_median"] == pytest.approx(np.median(scores))
        text = report.read_text()
        assert "| ppo | 2 | 1,024 |" in text and "| Table II's best stroke |" in text
        # resuming: nothing is run again; a lost result is run again, alone
        before = {f: f.stat().st_mtime_ns for f in files}
        files[0].unlink()
        benchmark.main(argv)
        after = {f: f.stat().st_mtime_ns for f in files}
        assert files[0].is_file() and after[files[0]] != before[files[0]]
        assert after[files[1]] == before[files[1]]
        # what a person wrote outside the marked sections survives a new report, in its place
        text = report.read_text()
        kept = "## What mattered\n\nNotes a person wrote.\n\n- one\n- two\n"
        mark = "<!-- benchmark-small-runs -->"
        report.write_text(text.replace(mark, kept + "\n" + mark))
        benchmark.main([*argv, "--report-only"])
        new = report.read_text()
        assert new.count("## What mattered") == 1 and kept + "\n" + mark in new
        assert new.replace(kept + "\n", "") == text
    finally:
        os.chdir(cwd)


def test_bad_arguments_are_user_errors(capsys):
    from roller_racer.lab import cli

    assert cli.main(["benchmark", "--algos", "dqn"]) == 2
    err = capsys.readouterr().err
    assert "unknown dqn" in err and "RollerRacer-v1" in err and "crossq-sbx" in err
    assert cli.main(["benchmark", "--seeds", "a-b"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert cli.main(["benchmark", "--task", "RollerRacer-v9"]) == 2
    assert "--task must be one of" in capsys.readouterr().err
    for archived in ("RollerRacer-v0", "RollerRacerRandom-v0"):
        assert cli.main(["benchmark", "--task", archived, "--report-only"]) == 2
        err = capsys.readouterr().err
        assert "history" in err and benchmark.ARCHIVED[archived] in err
    assert cli.main(["benchmark", "--task", STEADY, "--algos", "dqn"]) == 2
    err = capsys.readouterr().err
    assert "unknown dqn" in err and "ppo_lstm" in err
    argv = ["benchmark", "--task", RANDOM_V1, "--algos", "teacher_waist", "--set", "seed=1"]
    assert cli.main(argv) == 2
    assert "sb3 entries only" in capsys.readouterr().err


def test_the_nominal_grid_is_each_config_on_both_backends():
    """RollerRacer-v1's grid: each algorithm's config as the package ships it, and the same
    with ``backend=sbx`` at the same seeds and evaluation interval; every entry trains on the
    task as registered."""
    grid = tasks.get("RollerRacer-v1").grid
    for name, e in grid.items():
        if name.endswith("-sbx"):
            pair = grid[name.removesuffix("-sbx")]
            assert (e.config, e.every, e.overrides) == (pair.config, pair.every, "backend=sbx")
            a = benchmark.entry_config("RollerRacer-v1", name, 3)
            b = benchmark.entry_config("RollerRacer-v1", name.removesuffix("-sbx"), 3)
            assert a.pop("backend") == "sbx" and b.pop("backend") == "sb3" and a == b
        else:
            assert (e.config, e.overrides) == (f"{name}.yaml", "")
    benchmark.check_entries("RollerRacer-v1", [e for e in grid if "sbx" not in e], None)


# --- the committed agents of the benchmarks kept as history, against their runs' records

RANDOM_V0, PROTOTYPE_V0, GOAL_V0 = (
    "RollerRacerRandom-v0",
    "RollerRacerPrototype-v0",
    "RollerRacerGoal-v0",
)


def results_of(task: str) -> Path:
    return ROOT / benchmark.results_dir(task)


def random_task_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{STEADY}_1/{STEADY}.zip"))


def test_the_random_task_has_committed_agents():
    assert random_task_agents(), f"no agent committed under training/agents/<algo>/{STEADY}_1"


@pytest.mark.parametrize("agent", random_task_agents(), ids=lambda p: p.parent.name)
def test_a_committed_agent_of_the_random_task_scores_what_its_run_recorded(agent):
    """A committed agent of RollerRacerRandom-v0 is its benchmark run's kept model (the
    algorithm and seed of its config name the result file): driven on the first eight
    held-out vehicles, each forward vehicle whose score is stable is the recorded one within
    1%. Stable: the agent's scores under rounding-level noise on its observations (three
    copies, 1e-6) agree within 1e-4. A vehicle whose path wanders under that noise is not
    compared: another CPU's last bits move it farther than three copies show (on an AVX-512
    CPU, where PyTorch's kernels round otherwise than on the AVX2 CPU the runs were on, PPO's
    vehicle 0 scored 0.97-1.00 against the recorded 0.92), while every stable score there
    was the recorded one to four decimals."""
    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == STEADY
    recorded = json.loads(
        (results_of(RANDOM_V0) / a.cfg["algo"] / f"seed_{a.cfg['seed']}.json").read_text()
    )
    assert (recorded["env"], recorded["backend"]) == (RANDOM_V0, "sb3")
    policy, kw = agents.load(agent)[:2]
    n, copies = 8, 3
    params = robustness.draw(0.1, n, 0, kw)
    bound = np.array([analysis.optimal_stroke(p, None, 0.0)["speed"] for p in params])
    speed, _ = tally(policy, kw | {"domain_randomization": 0.1}, list(range(n)) * copies,
                     15000, 10000, noise=1e-6)  # fmt: skip
    scores = speed.reshape(copies, n) / bound
    forward = stable = 0
    for v, s in zip(recorded["vehicles"], recorded["scores"], strict=True):
        if v >= n:
            break
        assert bound[v] >= 0.1
        forward += 1
        lo, hi = scores[:, v].min(), scores[:, v].max()
        if hi - lo > 1e-4:
            continue  # wanders: what another CPU makes of it is not bounded by the copies
        assert abs(s - lo) <= 0.01 * abs(lo) + 1e-12, (v, s, lo, hi)
        stable += 1
    assert forward == sum(bound >= 0.1) and stable >= 1, (forward, stable)


def test_the_committed_prototype_agent_scores_what_its_run_recorded():
    """The committed agent of RollerRacerPrototype-v0 is its benchmark run's kept model (its
    config's seed names the result file): on the first six reported episodes, driven the
    full 300 s, each episode whose score (the tally's, along the start heading over Table
    II's bound) is stable is the recorded one within 1%. Stable: the scores under
    rounding-level noise on the observations (three copies, 1e-6) agree within 1e-4."""
    agent = AGENTS / "ppo" / f"{PROTOTYPE}_1"
    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == PROTOTYPE
    recorded = json.loads(
        (results_of(PROTOTYPE_V0) / "ppo" / f"seed_{a.cfg['seed']}.json").read_text()
    )
    assert (recorded["env"], recorded["backend"]) == (PROTOTYPE_V0, "sb3")
    policy, kw = agents.load(agent)[:2]
    n, copies = 6, 3
    steps = tasks.get(PROTOTYPE_V0).max_episode_steps
    k0 = int(round(tasks.SCORE_FROM / 0.02))
    kwargs = task_score.task_kwargs(PROTOTYPE_V0, kw)
    speed, _ = tally(policy, kwargs, list(range(n)) * copies, steps, k0, "start", 1e-6, clean=n)
    scores = speed.reshape(copies, n) / NOMINAL
    stable = 0
    for i, s in enumerate(recorded["scores"][:n]):
        lo, hi = scores[:, i].min(), scores[:, i].max()
        if hi - lo > 1e-4:
            continue  # wanders: what another CPU makes of it is not bounded by the copies
        assert abs(s - lo) <= 0.01 * abs(lo) + 1e-12, (i, s, lo, hi)
        stable += 1
    assert stable >= 1


@pytest.mark.parametrize("entry, config", [("ppo", "ppo_goal"), ("sac-her", "sac_her_goal")])
def test_the_shipped_goal_configs_are_the_benchmarks_entries(entry, config):
    """``training/configs/ppo_goal.yaml`` and ``sac_her_goal.yaml`` train what the grid's
    entries train (the committed agents are the entries' seed 0)."""
    cfg = yaml.safe_load((ROOT / "training" / "configs" / f"{config}.yaml").read_text())
    entry = benchmark.entry_config(GOAL_V0, entry, 0)
    for key in ("algo", "env_id", "total_timesteps", "num_envs", "policy", "normalize"):
        assert cfg[key] == entry[key], key
    for key in ("policy_kwargs", "hyperparams"):
        assert cfg[key] == entry[key], key
    assert agents.env_kwargs_of(cfg) == agents.env_kwargs_of(entry)
    assert agents.episode_steps_of(cfg) == agents.episode_steps_of(entry) == 3000
    for key in ("every", "task", "select"):
        assert cfg["eval"][key] == entry["eval"][key], key


def committed_goal_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{GOAL}_*/result.json"))


def test_there_are_committed_goal_agents_of_ppo_and_sac():
    assert [p.parent.name for p in committed_goal_agents()] == ["ppo", "sac"]


@pytest.mark.parametrize("agent", committed_goal_agents(), ids=lambda p: p.parent.name)
def test_a_committed_goal_agent_is_its_runs_kept_model_and_scores_its_record(agent):
    """A committed goal agent is its benchmark entry's kept model (the config's seed names
    the result file; SAC's agent was trained by ``roller-racer train`` and the entry's seed
    0 trained the same model again): its own record is the run's, goal by goal. On the
    first six held-out goals, each goal whose outcome is stable is the recorded one: reached
    alike, its time score within 1%. Stable: reached in all of three copies driven with
    rounding-level noise (1e-6) on the observations, with time scores within 1e-3 of each
    other (one step is 1/500 of a 20 s drive)."""
    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == GOAL
    entry = {"ppo": "ppo", "sac": "sac-her"}[agent.parent.name]
    run = json.loads((results_of(GOAL_V0) / entry / f"seed_{a.cfg['seed']}.json").read_text())
    assert (run["env"], run["backend"]) == (GOAL_V0, "sb3")
    recorded = json.loads((agent / "result.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (GOAL, "sb3")
    assert recorded["time_score"] == run["scores"] and recorded["success"] == run["success"]
    first = tasks.get(GOAL).scoring().held_out.first
    assert recorded["reset_seeds"][0] == first
    policy, kw = agents.load(agent)[:2]
    n = 6
    seeds = list(range(first, first + n))
    copies = [drive_goals(policy, kw, seeds, noise=1e-6 * (c > 0)) for c in range(3)]
    stable = 0
    for i in range(n):
        won = [c[i][0] for c in copies]
        sc = np.array([c[i][1] for c in copies])
        if not all(won) or sc.max() - sc.min() > 1e-3:
            continue
        assert recorded["success"][i]
        assert abs(recorded["time_score"][i] - sc[0]) <= 0.01 * sc[0], (i, sc)
        stable += 1
    assert stable >= 1
