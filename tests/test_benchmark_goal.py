"""roller-racer benchmark --task RollerRacerGoal-v0: a run selected on some goals and scored on
others (against single envs driven goal by goal here), its report, the shipped config as the
grid's entry, and the committed agent against its run's record. Needs the benchmark extra
(rliable)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from extras import need  # noqa: E402, I001

need("rliable")

from roller_racer import RollerRacerGoalEnv, tasks  # noqa: E402
from roller_racer.lab import agents  # noqa: E402
from roller_racer.lab import benchmark_task as bt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "training" / "agents"
TASK = "RollerRacerGoal-v0"
#: the id its committed agents run on as registered (the task with their phase clock)
AGENT_TASK = "RollerRacerGoal-v1"
RESULTS = ROOT / bt.results_dir(TASK)
HELD_OUT = bt.held_out_of(TASK)


def drive(policy, kw: dict, seeds: list[int], noise: float = 0.0) -> list[tuple[bool, float]]:
    """Each goal in a single env of its own, from its reset seed, until the env ends the
    episode or the task's time limit: reached, and the time score (the distance at the reset
    over the nominal bound, over the time taken; 0 where not reached), the observations
    with relative noise ``noise``."""
    from roller_racer import analysis

    bound = analysis.optimal_stroke()["speed"]
    steps = tasks.GOAL_TASKS[TASK].max_episode_steps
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
                result = (True, d0 / bound / (k * env.dt))
                break
        out.append(result)
    return out


def test_a_run_is_selected_on_some_goals_and_scored_on_others(tmp_path, monkeypatch):
    """A short PPO run of RollerRacerGoal-v1's grid: its evaluations score the selection
    goals (reset seeds 200000..), its result holds the kept model's scores on the reported
    goals (100000..), which are those of single envs driven here; the reference row is the
    reference controller's on the same goals; the report's tables carry both. The grid of
    version 0 (history) trained with the phase clock v0 lacks: it is refused, naming v1."""
    with pytest.raises(bt.UserError, match=f"runs on {AGENT_TASK}"):
        bt.check_entries(TASK, ["ppo"], None)
    rec = tasks.get(AGENT_TASK)
    three = replace(rec.scoring(), held_out=tasks.Seeds(100_000, 3))
    monkeypatch.setitem(tasks.GOAL_TASKS, AGENT_TASK, replace(rec, score=three))
    small = "total_timesteps=2048,num_envs=4,eval.every=1024,eval.task.episodes=2"
    runs = str(tmp_path / "runs")
    path = bt.run_one("ppo", 0, str(tmp_path / "results"), runs, small, AGENT_TASK)
    r = json.loads(path.read_text())
    assert path == tmp_path / "results" / "ppo" / "seed_0.json"
    assert (r["env"], r["backend"], r["algo"], r["budget"]) == (AGENT_TASK, "sb3", "ppo", 2048)
    assert r["selection"]["stat"] == "task.mean"
    assert [e["task"]["n"] for e in r["evaluations"]] == [2, 2]
    assert r["held_out"] == {"episodes": 3, "seed": 100_000} and len(r["scores"]) == 3
    policy, kw = agents.load(tmp_path / "runs" / "ppo" / "seed_0", "best")[:2]
    assert kw == {"action_mode": "velocity"}  # the phase clock is the task's
    want = drive(policy, kw | {"phase_clock": 0.4867}, [100_000, 100_001, 100_002])
    assert r["success"] == [w[0] for w in want]
    np.testing.assert_allclose(r["scores"], [w[1] for w in want], rtol=1e-12)
    written = bt.measure_references(AGENT_TASK, tmp_path / "results", ROOT)
    assert len(written) == len(rec.references)  # the committed agents and the controller
    ref = json.loads(
        (tmp_path / "results" / "references" / "reference_controller__goalstroke.json").read_text()
    )
    from roller_racer import GoalStroke

    want = drive(GoalStroke.from_analysis(), {}, [100_000, 100_001, 100_002])
    np.testing.assert_allclose(ref["scores"], [w[1] for w in want], rtol=1e-12)
    assert all(ref["success"])

    report = tmp_path / "report.md"
    summary = bt.write_report(AGENT_TASK, tmp_path / "results", report)
    assert summary["ppo"]["seeds"] == 1
    assert summary["ppo"]["iqm"] == pytest.approx(np.mean(r["scores"]))  # 3 scores: none cut
    text = report.read_text()
    for mark in ("table", "references", "plots", "runs"):
        assert f"<!-- benchmark-goal-v1-{mark} -->" in text
    assert "| ppo | 0 |" in text and (tmp_path / "report" / "scores.png").is_file()


@pytest.mark.parametrize("entry, config", [("ppo", "ppo_goal"), ("sac-her", "sac_her_goal")])
def test_the_shipped_goal_configs_are_the_benchmarks_entries(entry, config):
    """``training/configs/ppo_goal.yaml`` and ``sac_her_goal.yaml`` train what the grid's
    entries train (the committed agents are the entries' seed 0)."""
    cfg = yaml.safe_load((ROOT / "training" / "configs" / f"{config}.yaml").read_text())
    entry = bt.entry_config(TASK, entry, 0)
    for key in ("algo", "env_id", "total_timesteps", "num_envs", "policy", "normalize"):
        assert cfg[key] == entry[key], key
    for key in ("policy_kwargs", "hyperparams"):
        assert cfg[key] == entry[key], key
    assert agents.env_kwargs_of(cfg) == agents.env_kwargs_of(entry)
    assert agents.episode_steps_of(cfg) == agents.episode_steps_of(entry) == 3000
    for key in ("every", "task", "select"):
        assert cfg["eval"][key] == entry["eval"][key], key


@pytest.mark.parametrize("algo, entry", [("ppo", "ppo"), ("sac", "sac-her")])
def test_a_committed_goal_agent_is_its_benchmark_runs_kept_model(algo, entry):
    """The committed PPO and SAC agents of RollerRacerGoal-v0 are their benchmark entries'
    kept models (the config's seed names the result file; SAC's agent was trained by
    ``roller-racer train`` and the entry's seed 0 trained the same model again): each
    agent's own record is the run's, goal by goal."""
    agent = AGENTS / algo / f"{AGENT_TASK}_1"
    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == AGENT_TASK
    recorded = json.loads((RESULTS / entry / f"seed_{a.cfg['seed']}.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (TASK, "sb3")
    mine = json.loads((agent / "result.json").read_text())
    assert mine["time_score"] == recorded["scores"]  # the same model, the same goals
    assert mine["success"] == recorded["success"]


def committed_goal_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob(f"*/{AGENT_TASK}_*/result.json"))


def test_there_are_committed_goal_agents_of_ppo_and_sac():
    assert [p.parent.name for p in committed_goal_agents()] == ["ppo", "sac"]


@pytest.mark.parametrize("agent", committed_goal_agents(), ids=lambda p: p.parent.name)
def test_a_committed_goal_agent_scores_what_its_result_records(agent):
    """On the first six held-out goals, each goal whose outcome is stable is the recorded
    one: reached alike, its time score within 1%. Stable: reached in all of three copies
    driven with rounding-level noise (1e-6) on the observations, with time scores within
    1e-3 of each other (one step is 1/500 of a 20 s drive); another CPU's last bits can
    move a goal that is not farther than three copies show (see the random task's test of
    its committed agents)."""
    recorded = json.loads((agent / "result.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (AGENT_TASK, "sb3")
    assert recorded["reset_seeds"][0] == HELD_OUT["seed"]
    policy, kw = agents.load(agent)[:2]
    n = 6
    seeds = list(range(HELD_OUT["seed"], HELD_OUT["seed"] + n))
    copies = [drive(policy, kw, seeds, noise=1e-6 * (c > 0)) for c in range(3)]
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
