"""roller-racer benchmark --task RollerRacerPrototype-v0: a run selected on some episodes and
scored on others (against a tally of the task's score typed in here), its report, and the
committed agent against its run's record. Needs the benchmark extra (rliable)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

need("rliable")

from roller_racer import RollerRacerVectorEnv, analysis, tasks  # noqa: E402
from roller_racer.lab import agents, task_score  # noqa: E402
from roller_racer.lab import benchmark_task as bt  # noqa: E402

AGENTS = Path(__file__).resolve().parents[1] / "training" / "agents"
TASK = "RollerRacerPrototype-v0"
#: the id its committed agent runs on as registered (rewarded along the start heading)
AGENT_TASK = "RollerRacerPrototype-v1"
RESULTS = Path(__file__).resolve().parents[1] / bt.results_dir(TASK)
NOMINAL = analysis.optimal_stroke()["speed"]  # the task divides by Table II's bound


def tally(
    policy,
    kw: dict,
    seeds: list[int],
    steps: int,
    k0: int,
    noise: float = 0.0,
    clean: int = 0,
    per_vehicle: bool = False,
):
    """The task's score typed in from docs/prototype.md: the displacement of P from step k0
    to the end, projected on the heading psi of the reset, per second, over Table II's bound
    (version 0) or, ``per_vehicle``, over the episode's vehicle's best waisted stroke
    (version 1, ``analysis.optimal_waisted_stroke`` here); episodes of reset seeds ``seeds``
    in one vector env, the observations of all but the first ``clean`` with relative noise
    ``noise``."""
    n = len(seeds)
    env = RollerRacerVectorEnv(n, max_episode_steps=None, **kw)
    obs, _ = env.reset(seed=seeds)
    psi0 = np.array([env.state_dict(i)["psi"] for i in range(n)])
    rng = np.random.default_rng(0)
    state, start = None, np.ones(n, dtype=bool)
    for k in range(1, steps + 1):
        scale = 1 + noise * rng.standard_normal(obs.shape)
        scale[:clean] = 1.0
        o = obs * scale
        act, state = policy.predict(
            o.astype(np.float32), state=state, episode_start=start, deterministic=True
        )
        start[:] = False
        obs, _, terminated, _, info = env.step(np.asarray(act, dtype=np.float32))
        assert not terminated.any()
        if k == k0:
            x0, y0 = info["x"].copy(), info["y"].copy()
    d = (info["x"] - x0) * np.cos(psi0) + (info["y"] - y0) * np.sin(psi0)
    if not per_vehicle:
        return d / ((steps - k0) * env.dt) / NOMINAL
    bound = [analysis.optimal_waisted_stroke(env.env_params(i))["speed"] for i in range(n)]
    return d / ((steps - k0) * env.dt) / np.array(bound)


def test_a_run_is_selected_on_some_episodes_and_scored_on_others(tmp_path, monkeypatch):
    """A short PPO run of RollerRacerPrototype-v1's grid, with 8 s episodes scored from 2 s:
    its evaluations score the selection episodes (reset seeds 100000..), its result holds
    the scores of the kept model on the reported episodes (0..2), which are the tally's
    over each vehicle's own bound; the report's tables carry the run. The grid of version 0
    (history) trained with a keyword v0 lacks: it is refused, naming v1."""
    with pytest.raises(bt.UserError, match=f"runs on {AGENT_TASK}"):
        bt.check_entries(TASK, ["ppo"], None)
    rec = tasks.get(AGENT_TASK)
    three = replace(rec.scoring(), held_out=tasks.Seeds(0, 3))
    short = replace(rec, kwargs=dict(rec.kwargs, score_from=2.0), max_episode_steps=400)
    monkeypatch.setitem(tasks.TASKS, AGENT_TASK, replace(short, score=three))
    monkeypatch.setattr(task_score, "WINDOW", 1.0)
    small = "total_timesteps=1024,num_envs=2,eval.every=512,eval.seconds=4,eval.tail=2,"
    small += "eval.task.episodes=2,"
    small += "hyperparams.n_steps=256,hyperparams.batch_size=64,max_episode_steps=400"
    path = bt.run_one(
        "ppo", 0, str(tmp_path / "results"), str(tmp_path / "runs"), small, AGENT_TASK
    )
    r = json.loads(path.read_text())
    assert path == tmp_path / "results" / "ppo" / "seed_0.json"
    assert (r["env"], r["backend"], r["algo"], r["budget"]) == (AGENT_TASK, "sb3", "ppo", 1024)
    assert r["selection"]["stat"] == "task.mean"
    assert [e["task"]["n"] for e in r["evaluations"]] == [2, 2]
    assert r["held_out"] == {"episodes": 3, "seed": 0} and len(r["scores"]) == 3
    policy, kw = agents.load(tmp_path / "runs" / "ppo" / "seed_0", "best")[:2]
    assert "reward_axis" not in kw  # the task's own (v1: start_heading)
    kwargs = task_score.task_kwargs(AGENT_TASK, kw)
    want = tally(policy, kwargs, [0, 1, 2], 400, 100, clean=3, per_vehicle=True)
    np.testing.assert_allclose(r["scores"], want, rtol=1e-9)
    assert r["summary"]["median"] == pytest.approx(np.median(r["scores"]))

    report = tmp_path / "report.md"
    summary = bt.write_report(AGENT_TASK, tmp_path / "results", report)
    assert summary["ppo"]["seeds"] == 1
    assert summary["ppo"]["iqm"] == pytest.approx(np.mean(r["scores"]))  # 3 scores: none cut
    text = report.read_text()
    for mark in ("table", "references", "plots", "runs"):
        assert f"<!-- benchmark-prototype-v1-{mark} -->" in text
    assert "| ppo | 0 |" in text and (tmp_path / "report" / "scores.png").is_file()


def test_the_committed_agent_scores_what_its_run_recorded():
    """The committed agent of RollerRacerPrototype-v0 is its benchmark run's kept model (its
    config's seed names the result file): on the first six reported episodes, driven the
    full 300 s, each episode whose score (the tally's) is stable is the recorded one within
    1%. Stable: the scores under rounding-level noise on the observations (three copies,
    1e-6) agree within 1e-4. An episode whose path wanders under that noise is not
    compared: another CPU's last bits move it farther than three copies show (see the
    random task's test of its committed agents)."""
    agent = AGENTS / "ppo" / f"{AGENT_TASK}_1"
    a = agents.locate(agent)
    assert agents.env_id_of(a.cfg) == AGENT_TASK
    recorded = json.loads((RESULTS / "ppo" / f"seed_{a.cfg['seed']}.json").read_text())
    assert (recorded["env"], recorded["backend"]) == (TASK, "sb3")
    policy, kw = agents.load(agent)[:2]
    n, copies = 6, 3
    steps = tasks.TASKS[TASK].max_episode_steps
    k0 = int(round(tasks.SCORE_FROM / 0.02))
    kwargs = task_score.task_kwargs(TASK, kw)
    scores = tally(policy, kwargs, list(range(n)) * copies, steps, k0, 1e-6, clean=n)
    scores = scores.reshape(copies, n)
    stable = 0
    for i, s in enumerate(recorded["scores"][:n]):
        lo, hi = scores[:, i].min(), scores[:, i].max()
        if hi - lo > 1e-4:
            continue  # wanders: what another CPU makes of it is not bounded by the copies
        assert abs(s - lo) <= 0.01 * abs(lo) + 1e-12, (i, s, lo, hi)
        stable += 1
    assert stable >= 1
