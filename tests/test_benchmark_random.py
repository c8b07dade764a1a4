"""roller-racer benchmark --task RollerRacerRandom-v0: the aggregates (against a hand-computed
IQM over runs and vehicles), the order of the grid, a run scored on held-out vehicles, the
teacher entry and its ablations, and the command's refusals. Needs the benchmark extra."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

need("rliable")
need("sb3_contrib")

from roller_racer import analysis  # noqa: E402
from roller_racer.lab import agents, benchmark, robustness  # noqa: E402
from roller_racer.lab import benchmark_random as br  # noqa: E402


def fake_run(entry: str, seed: int, scores: list[float], table_ii: float = 1.0) -> dict:
    s = robustness.summary(np.array(scores))
    return {
        "entry": entry,
        "seed": seed,
        "budget": 100,
        "vehicles": list(range(len(scores))),
        "scores": scores,
        "summary": s,
        "table_ii": table_ii,
        "train_seconds": 10.0 + seed,
        "time_to": {"0.95": {"steps": 10, "seconds": 2.0 + seed} if seed < 2 else None},
    }


def test_the_aggregates_against_a_hand_computed_iqm_over_runs_and_vehicles():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.5, 1.0, (4, 10))  # four runs on ten vehicles
    x[3, :3] = -0.5  # a run that fails on three vehicles
    runs = [fake_run("ppo", i, list(x[i])) for i in range(4)]
    s = br.summarise(runs, reps=300)
    flat = np.sort(x.ravel())  # 40 scores: the IQM drops ten at each end
    assert s["iqm"] == pytest.approx(flat[10:30].mean(), abs=1e-12)
    assert s["ci"][0] <= s["iqm"] <= s["ci"][1]
    assert s["median_of_medians"] == pytest.approx(np.median(np.median(x, axis=1)))
    p10 = [np.quantile(row, 0.1) for row in x]
    assert s["median_of_p10"] == pytest.approx(np.median(p10))
    assert s["min_p10"] == pytest.approx(min(p10))
    # time to 0.95: seeds 0 and 1 reached it, two of four is not more than half
    assert s["reached_0.95"] == 2 and s["median_seconds_to_0.95"] is None
    assert s["median_train_seconds"] == pytest.approx(11.5)
    # the targets, each one on its own
    good = fake_run("x", 0, [0.99] * 9 + [0.96])
    assert br.meets(good)
    assert not br.meets(fake_run("x", 0, [0.99] * 8 + [0.94, 0.94]))  # 10th percentile
    assert not br.meets(fake_run("x", 0, [0.979] * 10))  # median
    assert not br.meets(good | {"table_ii": 0.989})
    with pytest.raises(ValueError, match="other vehicles"):
        br.summarise([runs[0], runs[1] | {"vehicles": list(range(1, 11))}])


def test_the_grid_runs_seed_by_seed_and_an_ablation_after_its_teacher(tmp_path):
    (tmp_path / "ppo").mkdir()
    (tmp_path / "ppo" / "seed_1.json").write_text("{}")  # done: not run again
    todo = br.plan(["student_clipped_targets", "ppo", "ppo_teacher_student"], [0, 1], tmp_path)
    assert todo == [
        ("ppo", 0),
        ("ppo_teacher_student", 0),
        ("student_clipped_targets", 0),
        ("ppo_teacher_student", 1),
        ("student_clipped_targets", 1),
    ]
    pending = todo[1:]
    assert br.can_start("student_clipped_targets", 0, pending, []) is False
    assert br.can_start("student_clipped_targets", 1, [("ppo", 0)], [("ppo_teacher_student", 0)])
    assert not br.can_start("student_clipped_targets", 0, [], [("ppo_teacher_student", 0)])
    assert br.can_start("ppo", 3, pending, pending)


def test_an_sb3_run_is_selected_on_some_vehicles_and_scored_on_others(tmp_path, monkeypatch):
    """A short PPO run of the grid: its evaluations drive the selection vehicles (reset seeds
    100000..), its result holds the held-out vehicles' scores, and those are the scores of
    its kept model on the vehicles robustness reports, each over its own bound computed
    here from the vehicle's parameters."""
    monkeypatch.setitem(br.HELD_OUT, "vehicles", 12)
    monkeypatch.setitem(br.HELD_OUT, "seconds", 20.0)
    monkeypatch.setitem(br.HELD_OUT, "tail", 10.0)
    small = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10,"
    small += "eval.robustness.vehicles=2"
    path = br.run_one("ppo", 0, str(tmp_path / "results"), str(tmp_path / "runs"), small)
    r = json.loads(path.read_text())
    assert path == tmp_path / "results" / "ppo" / "seed_0.json"
    assert (r["env"], r["backend"], r["algo"], r["budget"]) == (br.TASK, "sb3", "ppo", 2048)
    assert r["selection"]["seed"] == 100_000 and r["selection"]["vehicles"] == 2
    assert [e["robustness"]["n"] <= 2 for e in r["evaluations"]] == [True, True]
    assert r["held_out"]["seed"] == 0 and r["held_out"]["vehicles"] == 12
    # the forward vehicles, from each one's own best stroke
    params = robustness.draw(0.1, 12, 0, {"action_mode": "velocity"})
    bounds = np.array([analysis.optimal_stroke(p, None, 0.0)["speed"] for p in params])
    forward = [i for i in range(12) if bounds[i] >= 0.1]
    assert r["vehicles"] == forward and r["held_out"]["no_forward"] == [
        i for i in range(12) if i not in forward
    ]
    policy, kw = agents.load(tmp_path / "runs" / "ppo" / "seed_0", "best")[:2]
    speed = robustness.drive(policy, 0.1, 12, 0, kw, 20.0, 10.0)["speed"]
    np.testing.assert_allclose(r["scores"], speed[forward] / bounds[forward], rtol=1e-9)
    assert r["summary"]["median"] == pytest.approx(np.median(r["scores"]))


def test_the_teacher_entry_and_its_ablations_score_a_seeds_agent(tmp_path, monkeypatch):
    """A small teacher in the teacher entry's run folder is scored as it is (not trained
    again); its ablations read it; the teacher from rest drives each vehicle's stroke of its
    own parameters, so on Table II it drives the teacher's stroke for Table II."""
    from roller_racer.lab import teacher

    monkeypatch.setitem(br.HELD_OUT, "vehicles", 8)
    monkeypatch.setitem(br.HELD_OUT, "seconds", 20.0)
    monkeypatch.setitem(br.HELD_OUT, "tail", 10.0)
    runs, results = tmp_path / "runs", tmp_path / "results"
    with pytest.raises(benchmark.UserError, match="not there yet"):
        br.run_one("teacher_from_rest", 0, str(results), str(runs))
    agent = runs / "ppo_teacher_student" / "seed_0"
    small = ["--teacher-episodes", "64", "--num-envs", "32", "--student-vehicles", "30"]
    teacher.main([str(agent), *small, "--epochs", "2"])
    stamp = (agent / "teacher.zip").stat().st_mtime_ns
    r = json.loads(br.run_one("ppo_teacher_student", 0, str(results), str(runs)).read_text())
    assert (agent / "teacher.zip").stat().st_mtime_ns == stamp
    assert r["algo"] == teacher.ALGO and r["budget"] == 64 and r["time_to"] is None
    assert len(r["scores"]) == len(r["vehicles"]) <= 8
    for entry in ("teacher_from_rest", "student_clipped_targets"):
        a = json.loads(br.run_one(entry, 0, str(results), str(runs)).read_text())
        assert a["varies"] == str(agent) and a["vehicles"] == r["vehicles"]
    from stable_baselines3 import PPO

    model = PPO.load(agent / "teacher.zip", device="cpu")
    kw = {"action_mode": "velocity"}
    gait = teacher.from_rest(model, robustness.draw(0.0, 1, 0, kw), 0.1, kw)
    bound = benchmark.bound_of(kw)
    expected = robustness.drive(gait, 0.0, 1, 0, kw, 20.0, 10.0)["speed"][0] / bound
    a = json.loads((results / "teacher_from_rest" / "seed_0.json").read_text())
    assert a["table_ii"] == pytest.approx(expected, rel=1e-12)


def test_the_report_fills_its_marked_sections_and_keeps_the_prose(tmp_path):
    results, report = tmp_path / "results", tmp_path / "docs" / "benchmark-random.md"
    for seed in range(3):
        r = fake_run("ppo", seed, [0.9 + 0.01 * seed + 0.001 * v for v in range(10)])
        r["machine"] = {"cpu": "A CPU", "cores": 2}
        (results / "ppo").mkdir(parents=True, exist_ok=True)
        (results / "ppo" / f"seed_{seed}.json").write_text(json.dumps(r))
    report.parent.mkdir()
    prose = "# Title\n\nWords a person wrote.\n\n<!-- benchmark-random-table -->\nold\n"
    report.write_text(prose + "<!-- /benchmark-random-table -->\n\nMore words.\n")
    br.write_report(results, report)
    text = report.read_text()
    assert text.startswith("# Title\n\nWords a person wrote.\n\n") and "More words." in text
    assert "old" not in text and "| ppo | sb3 | 3 | 100 |" in text
    for mark in ("table", "references", "plots", "runs"):
        assert text.count(f"<!-- benchmark-random-{mark} -->") == 1
    assert (report.parent / "benchmark-random" / "profiles.png").stat().st_size > 1000
    br.write_report(results, report)
    assert report.read_text() == text


def test_bad_task_arguments_are_user_errors(capsys):
    from roller_racer.lab import cli

    assert cli.main(["benchmark", "--task", "RollerRacer-v9"]) == 2
    assert "--task must be one of" in capsys.readouterr().err
    random = ["benchmark", "--task", br.TASK]
    assert cli.main([*random, "--algos", "dqn"]) == 2
    err = capsys.readouterr().err
    assert "unknown dqn" in err and "ppo_lstm" in err and "ppo_teacher_student" in err
    assert cli.main([*random, "--robustness-only"]) == 2
    assert "held-out vehicles" in capsys.readouterr().err
    assert cli.main([*random, "--algos", "ppo_teacher_student", "--set", "seed=1"]) == 2
    assert "sb3 entries only" in capsys.readouterr().err


AGENTS = Path(__file__).resolve().parents[1] / "training" / "agents"
RESULTS = Path(__file__).resolve().parents[1] / br.RESULTS


def random_task_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{br.AGENT_TASK}_1/{br.AGENT_TASK}.zip"))


def test_the_random_task_has_committed_agents():
    where = f"training/agents/<algo>/{br.AGENT_TASK}_1"
    assert random_task_agents(), f"no agent committed under {where}"


def drive_copies(policy, kw: dict, n: int, copies: int, noise: float = 1e-6) -> np.ndarray:
    """The score's speed (typed in from docs/tasks.md: the displacement of P over the last
    100 s of 300 s from rest, projected on the plain mean of psi over those steps, per
    second) of ``copies`` runs of vehicles 0..n-1 in one vector env: the first copy as it
    is, the others with relative noise on their observations."""
    from roller_racer import RollerRacerVectorEnv

    env = RollerRacerVectorEnv(n * copies, domain_randomization=0.1, max_episode_steps=None, **kw)
    obs, info = env.reset(seed=list(range(n)) * copies)
    rng = np.random.default_rng(0)
    steps, tail = 15000, 5000
    assert env.dt == 0.02
    state, start = None, np.ones(n * copies, dtype=bool)
    psi = np.zeros(n * copies)
    for k in range(1, steps + 1):
        scale = 1 + noise * rng.standard_normal(obs.shape)
        scale[:n] = 1.0
        act, state = policy.predict(
            (obs * scale).astype(np.float32), state=state, episode_start=start, deterministic=True
        )
        start[:] = False
        obs, _, terminated, _, info = env.step(np.asarray(act, dtype=np.float32))
        assert not terminated.any()
        if k == steps - tail:
            x0, y0 = info["x"].copy(), info["y"].copy()
        elif k > steps - tail:
            psi += [env.state_dict(i)["psi"] for i in range(n * copies)]
    heading = psi / tail
    d = (info["x"] - x0) * np.cos(heading) + (info["y"] - y0) * np.sin(heading)
    return (d / (tail * env.dt)).reshape(copies, n)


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
    assert agents.env_id_of(a.cfg) == br.AGENT_TASK
    recorded = json.loads((RESULTS / a.cfg["algo"] / f"seed_{a.cfg['seed']}.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (br.TASK, "sb3")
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
