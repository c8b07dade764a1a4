"""The randomised tasks' benchmarks (``roller_racer.lab.benchmark_task`` on the records of
RollerRacerRandomSteadyAxis-v0, whose per-step learners' agents run on it, and
RollerRacerRandom-v1, whose teacher-student entries do): the aggregates against a hand-computed
IQM over runs and vehicles, an sb3 run and a teacher run scored on held-out vehicles (against
a tally typed in here, each vehicle over its own waisted bound computed here), and the
command's refusals; then the committed agents of RollerRacerRandom-v0's benchmark (history:
its results are kept as they were) against their runs' records. Needs the benchmark extra."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

need("rliable")
need("sb3_contrib")

from roller_racer import analysis, tasks  # noqa: E402
from roller_racer.lab import agents, robustness  # noqa: E402
from roller_racer.lab import benchmark_task as bt  # noqa: E402

STEADY, V1 = "RollerRacerRandomSteadyAxis-v0", "RollerRacerRandom-v1"
#: RollerRacerRandom-v0's benchmark (history) and the id its per-step agents run on
TASK, AGENT_TASK = "RollerRacerRandom-v0", STEADY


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


def test_the_aggregates_against_a_hand_computed_iqm_over_runs_and_vehicles():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 1.0, (4, 10))  # four runs on ten vehicles
    x[3, :3] = -0.5  # a run that fails on three vehicles
    runs = [fake_run("ppo", i, list(x[i])) for i in range(4)]
    s = bt.summarise(STEADY, runs, reps=300)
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
    assert bt.meets(STEADY, good)
    assert not bt.meets(STEADY, fake_run("x", 0, [0.99] * 8 + [0.94, 0.94]))  # 10th percentile
    assert not bt.meets(STEADY, fake_run("x", 0, [0.979] * 10))  # median
    assert not bt.meets(STEADY, fake_run("x", 0, [0.99] * 9 + [0.96], table_ii=0.989))


def tally(policy, kw: dict, seeds: list[int], steps: int, tail: int, noise: float = 0.0):
    """The score's speed (typed in from docs/tasks.md: the displacement of P over the last
    ``tail`` steps, projected on the plain mean of psi over those steps, per second) of the
    episodes of reset seeds ``seeds`` in one vector env, the observations of all but the
    first ``len(set(seeds))`` with relative noise ``noise``; and each episode's vehicle."""
    from roller_racer import RollerRacerVectorEnv

    n = len(seeds)
    env = RollerRacerVectorEnv(n, max_episode_steps=None, **kw)
    obs, info = env.reset(seed=seeds)
    assert env.dt == 0.02  # (steps counted at the tasks' dt)
    vehicles = [env.env_params(i) for i in range(n)]
    rng = np.random.default_rng(0)
    clean = len(set(seeds))
    state, start = None, np.ones(n, dtype=bool)
    psi = np.zeros(n)
    for k in range(1, steps + 1):
        scale = 1 + noise * rng.standard_normal(obs.shape)
        scale[:clean] = 1.0
        act, state = policy.predict(
            (obs * scale).astype(np.float32), state=state, episode_start=start, deterministic=True
        )
        start[:] = False
        obs, _, terminated, _, info = env.step(np.asarray(act, dtype=np.float32))
        assert not terminated.any()
        if k == steps - tail:
            x0, y0 = info["x"].copy(), info["y"].copy()
        elif k > steps - tail:
            psi += [env.state_dict(i)["psi"] for i in range(n)]
    heading = psi / tail
    d = (info["x"] - x0) * np.cos(heading) + (info["y"] - y0) * np.sin(heading)
    return d / (tail * env.dt), vehicles


def short(monkeypatch, task: str, vehicles: int) -> None:
    """The task's record with 20 s episodes scored from 10 s and ``vehicles`` held out."""
    rec = tasks.get(task)
    score = replace(rec.scoring(), held_out=tasks.Seeds(0, vehicles))
    kw = dict(rec.kwargs, score_from=10.0)
    monkeypatch.setitem(
        tasks.TASKS, task, replace(rec, kwargs=kw, max_episode_steps=1000, score=score)
    )


def check_scores(task: str, r: dict, policy, kw: dict, n: int) -> None:
    """The result's scores, and its Table II score, are the tally's over each vehicle's own
    best waisted stroke (analysis.optimal_waisted_stroke, here)."""
    from roller_racer.lab.task_score import task_kwargs

    speed, vehicles = tally(policy, task_kwargs(task, kw), list(range(n)), 1000, 500)
    bound = np.array([analysis.optimal_waisted_stroke(v)["speed"] for v in vehicles])
    assert (bound >= 0.1).all()  # the task drew the slow ones again
    np.testing.assert_allclose(r["scores"], speed / bound, rtol=1e-9)
    nominal, _ = tally(
        policy, task_kwargs(task, kw) | {"domain_randomization": 0.0}, [0], 1000, 500
    )
    want = nominal[0] / analysis.optimal_waisted_stroke()["speed"]
    assert r["summary"]["table_ii"] == pytest.approx(want, rel=1e-9)


def test_an_sb3_run_is_selected_on_some_vehicles_and_scored_on_others(tmp_path, monkeypatch):
    """A short PPO run of the per-step grid: its evaluations drive the selection vehicles
    (reset seeds 100000..), its result holds every held-out vehicle's score (the redrawn
    ones as redrawn) and the Table II score, the tally's."""
    short(monkeypatch, STEADY, 12)
    small = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10,"
    small += "eval.robustness.vehicles=2"
    path = bt.run_one("ppo", 0, str(tmp_path / "results"), str(tmp_path / "runs"), small, STEADY)
    r = json.loads(path.read_text())
    assert (r["env"], r["backend"], r["algo"], r["budget"]) == (STEADY, "sb3", "ppo", 2048)
    assert r["selection"]["stat"] == "robustness.p10"
    assert [e["robustness"]["n"] <= 2 for e in r["evaluations"]] == [True, True]
    assert r["held_out"] == {"episodes": 12, "seed": 0} and len(r["scores"]) == 12
    policy, kw, cfg = agents.load(tmp_path / "runs" / "ppo" / "seed_0", "best")[:3]
    assert agents.env_id_of(cfg) == STEADY  # trained on the task: heading_tau=20 observed
    check_scores(STEADY, r, policy, kw, 12)


def test_a_teacher_entry_scores_the_agent_in_its_folder(tmp_path, monkeypatch):
    """A small teacher in the teacher entry's run folder is scored as it is (not trained
    again) on every held-out vehicle of RollerRacerRandom-v1, against the tally."""
    from roller_racer.lab import teacher

    short(monkeypatch, V1, 8)
    runs, results = tmp_path / "runs", tmp_path / "results"
    agent = runs / "ppo_teacher_student" / "seed_0"
    small = ["--teacher-episodes", "64", "--num-envs", "32", "--student-vehicles", "30"]
    teacher.main([str(agent), *small, "--epochs", "2"])
    stamp = (agent / "teacher.zip").stat().st_mtime_ns
    path = bt.run_one("ppo_teacher_student", 0, str(results), str(runs), None, V1)
    r = json.loads(path.read_text())
    assert (agent / "teacher.zip").stat().st_mtime_ns == stamp
    assert (r["env"], r["kind"], r["algo"], r["budget"]) == (V1, "teacher", teacher.ALGO, 64)
    assert r["time_to"] == {k: None for k in bt.target_keys(V1)}
    policy, kw = agents.load(agent)[:2]
    check_scores(V1, r, policy, kw, 8)


def test_bad_task_arguments_are_user_errors(capsys):
    from roller_racer.lab import cli

    assert cli.main(["benchmark", "--task", "RollerRacer-v9"]) == 2
    assert "--task must be one of" in capsys.readouterr().err
    assert cli.main(["benchmark", "--task", TASK, "--report-only"]) == 2
    err = capsys.readouterr().err
    assert "history" in err and STEADY in err and V1 in err
    assert cli.main(["benchmark", "--task", STEADY, "--algos", "dqn"]) == 2
    err = capsys.readouterr().err
    assert "unknown dqn" in err and "ppo_lstm" in err
    assert cli.main(["benchmark", "--task", V1, "--robustness-only"]) == 2
    assert "held-out vehicles" in capsys.readouterr().err
    assert cli.main(["benchmark", "--task", V1, "--algos", "teacher_waist", "--set", "seed=1"]) == 2
    assert "sb3 entries only" in capsys.readouterr().err


AGENTS = Path(__file__).resolve().parents[1] / "training" / "agents"
RESULTS = Path(__file__).resolve().parents[1] / "training" / "benchmark" / TASK


def random_task_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{AGENT_TASK}_1/{AGENT_TASK}.zip"))


def test_the_random_task_has_committed_agents():
    where = f"training/agents/<algo>/{AGENT_TASK}_1"
    assert random_task_agents(), f"no agent committed under {where}"


def drive_copies(policy, kw: dict, n: int, copies: int, noise: float = 1e-6) -> np.ndarray:
    """The score's speed (``tally``: the last 100 s of 300 s from rest) of ``copies`` runs of
    vehicles 0..n-1 within +-10% in one vector env: the first copy as it is, the others with
    relative noise on their observations."""
    seeds = list(range(n)) * copies
    speed, _ = tally(policy, kw | {"domain_randomization": 0.1}, seeds, 15000, 5000, noise)
    return speed.reshape(copies, n)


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
    from roller_racer.lab import agents

    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == AGENT_TASK
    recorded = json.loads((RESULTS / a.cfg["algo"] / f"seed_{a.cfg['seed']}.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (TASK, "sb3")
    policy, kw = agents.load(agent)[:2]
    n = 8
    params = robustness.draw(0.1, n, 0, kw)
    bound = np.array([analysis.optimal_stroke(p, None, 0.0)["speed"] for p in params])
    scores = drive_copies(policy, kw, n, 3) / bound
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
