"""Adding a task is one record (issue #52 item 5): a task registered here with
``tasks.register`` (a record only, on the env's existing keywords) is a Gymnasium id and runs
through ``roller-racer benchmark --task`` and ``roller-racer robustness --task`` with no
module of its own. Its benchmark's scores are checked against a tally typed in here (the
prototype test's: the displacement along the start heading over the scored part, per
second, over Table II's bound). Needs the benchmark extra (rliable)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from extras import need  # noqa: E402, I001

need("rliable")

from test_benchmark import NOMINAL, tally  # noqa: E402

from roller_racer import analysis, tasks  # noqa: E402
from roller_racer.gaits import StrokeGait  # noqa: E402
from roller_racer.lab import benchmark, robustness, task_score  # noqa: E402
from roller_racer.lab.cli import UserError  # noqa: E402

ID = "RollerRacerTiny-v0"
#: 8 s episodes scored from 2 s, along the start heading over Table II's bound, on vehicles
#: within +-5%: keywords every drive task already has
TINY = tasks.Task(
    ID,
    {
        "domain_randomization": 0.05,
        "score_from": 2.0,
        "score_axis": "start_heading",
        "score_bound": "nominal",
        "min_bound": 0.1,
    },
    400,
    vehicle="Table II within +-5% (a test's)",
    summary="progress along the start heading from 2 s / the nominal bound",
    score=tasks.Score(
        held_out=tasks.Seeds(0, 3), selection=tasks.Seeds(100_000, 2), targets={"median": 0.5}
    ),
    bound="the drawn vehicle's best stroke gait's speed (m/s); the score divides by Table II's",
    references={
        "Table II's best stroke": "nominal_stroke",
        "each vehicle's best stroke": "own_stroke",
    },
    train_set=f"env_id={ID},eval.task.episodes=2,eval.select=task.mean",
    grid={
        "ppo": tasks.Entry(
            "ppo.yaml",
            1,
            512,
            "total_timesteps=1024,num_envs=2,hyperparams.n_steps=256,hyperparams.batch_size=64,"
            "eval.seconds=4,eval.tail=2,checkpoint_every=512",
        )
    },
)


def score(policy, kw: dict) -> np.ndarray:
    """The tally's scores of the three held-out episodes: along the start heading from 2 s,
    over Table II's bound."""
    return tally(policy, kw, [0, 1, 2], 400, 100, "start")[0] / NOMINAL


@pytest.fixture
def tiny():
    tasks.register(TINY)
    yield TINY
    tasks.unregister(ID)


def test_a_registered_record_is_a_gymnasium_task(tiny):
    """gym.make gives the record's env: its keywords, its episode length, and the bound and
    the score in info (the score from the kernel at the episode's end)."""
    assert tasks.get(ID) is tiny and tiny in tasks.all()
    env = gym.make(ID)
    assert env.spec is not None and env.spec.max_episode_steps == 400
    _, info = env.reset(seed=0)
    # the drawn vehicle's best stroke (the score divides by Table II's: score_bound)
    (vehicle,) = robustness.draw(0.05, 1, 0)
    assert info["bound"] == pytest.approx(analysis.optimal_stroke(vehicle)["speed"], rel=1e-12)
    for _ in range(400):
        *_, truncated, info = env.step(np.zeros(1, np.float32))
    assert truncated and np.isfinite(info["score"])
    env.close()


def test_register_refuses_what_is_not_a_new_record():
    with pytest.raises(ValueError, match="registered already"):
        tasks.register(tasks.get("RollerRacer-v1"))
    with pytest.raises(ValueError, match="Name-v<version>"):
        tasks.register(tasks.Task("RollerRacerTiny"))
    with pytest.raises(ValueError, match="roller_racer.tasks.Task"):
        tasks.register({"id": ID})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="built-in"):
        tasks.unregister("RollerRacer-v1")
    assert ID not in gym.registry and ID not in tasks.TASKS


def test_a_record_runs_through_the_benchmark_and_robustness(tiny, tmp_path):
    """``roller-racer benchmark --task`` on the record alone: its one run (trained in a
    process of its own, which registers the record it is given), scored on the record's
    three held-out episodes, and its reference row, each the tally's; the report; then
    ``roller-racer robustness --task`` on the run's model, on the record's vehicles."""
    results, runs, report = tmp_path / "results", tmp_path / "runs", tmp_path / "tiny.md"
    argv = ["--task", ID, "--results", str(results), "--runs-dir", str(runs)]
    summary = benchmark.main([*argv, "--report", str(report)])
    r = json.loads((results / "ppo" / "seed_0.json").read_text())
    assert (r["env"], r["backend"], r["budget"]) == (ID, "sb3", 1024)
    assert r["held_out"] == {"episodes": 3, "seed": 0} and set(r["time_to"]) == {"median >= 0.5"}
    assert [e["task"]["n"] for e in r["evaluations"]] == [2, 2]
    from roller_racer.lab import agents

    policy, kw = agents.load(runs / "ppo" / "seed_0", "best")[:2]
    want = tally(policy, task_score.task_kwargs(ID, kw), [0, 1, 2], 400, 100, "start")[0] / NOMINAL
    np.testing.assert_allclose(r["scores"], want, rtol=1e-9)

    velocity = task_score.task_kwargs(ID, {"action_mode": "velocity"})
    ref = json.loads((results / "references" / "table_ii_s_best_stroke.json").read_text())
    s = analysis.optimal_stroke()
    gait = StrokeGait(s["amplitude"], s["rate"], s["accel"])
    np.testing.assert_allclose(ref["scores"], score(gait, velocity), rtol=1e-9)
    assert (ref["env"], ref["backend"]) == (ID, "reference")
    # each episode's vehicle (drawn here as robustness draws them) with its own best stroke
    own = [analysis.optimal_stroke(p) for p in robustness.draw(0.05, 3, 0, TINY.kwargs)]
    amps, rates = np.array([o["amplitude"] for o in own]), np.array([o["rate"] for o in own])
    gait = StrokeGait(amps, rates, own[0]["accel"])
    ref = json.loads((results / "references" / "each_vehicle_s_best_stroke.json").read_text())
    np.testing.assert_allclose(ref["scores"], score(gait, velocity), rtol=1e-9)
    assert not np.allclose(amps, s["amplitude"]) or not np.allclose(rates, s["rate"])

    assert summary["ppo"]["seeds"] == 1
    text = report.read_text()
    assert "<!-- benchmark-tiny-table -->" in text and "| ppo | 0 |" in text

    res = robustness.main(
        [str(runs / "ppo" / "seed_0"), "--task", ID, "--vehicles", "3", "--seconds", "4",
         "--tail", "2", "--out", str(tmp_path / "robustness")]
    )  # fmt: skip
    assert res["spread"] == tiny.kwargs["domain_randomization"] and res["vehicles"] == 3
    with pytest.raises(UserError, match="--task must be one of"):  # one it does not know
        benchmark.main(["--task", "RollerRacerTiny-v9", "--report-only"])


def test_a_benchmark_run_cut_off_resumes_from_its_last_point(tiny, tmp_path, capsys):
    """A run of the grid cut off after its resume point (here by an error at its second
    evaluation) is resumed by the benchmark's next attempt, not trained again: it ends with
    the parameters of a run never cut off, to the bit, and scores alike (issue #58)."""
    import torch
    from stable_baselines3 import PPO

    from roller_racer.lab import resume
    from roller_racer.lab.train import _check_config, train

    whole = benchmark.run_one("ppo", 0, str(tmp_path / "a"), str(tmp_path / "runs_a"), None, ID)
    cfg = benchmark.entry_config(ID, "ppo", 0)
    run_dir = tmp_path / "runs_b" / "ppo" / "seed_0"

    def cut(evaluator) -> bool:
        if evaluator.num_timesteps >= 1024:
            raise RuntimeError("cut off")
        return True

    with pytest.raises(RuntimeError, match="cut off"):
        train(cfg, _check_config(cfg), run_dir, 0, on_evaluation=cut)
    assert (run_dir / resume.RESUME_FILE).is_file() and not (run_dir / "metrics.json").exists()
    capsys.readouterr()
    again = benchmark.run_one("ppo", 0, str(tmp_path / "b"), str(tmp_path / "runs_b"), None, ID)
    assert "cut off at step 512: resumed" in capsys.readouterr().out
    a = PPO.load(tmp_path / "runs_a" / "ppo" / "seed_0" / "model.zip", device="cpu")
    b = PPO.load(run_dir / "model.zip", device="cpu")
    for k, v in a.policy.state_dict().items():
        assert torch.equal(v, b.policy.state_dict()[k]), k
    ra, rb = json.loads(whole.read_text()), json.loads(again.read_text())
    assert ra["scores"] == rb["scores"]
    assert [e["timesteps"] for e in ra["evaluations"]] == [
        e["timesteps"] for e in rb["evaluations"]
    ]
