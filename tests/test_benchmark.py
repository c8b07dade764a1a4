"""roller-racer benchmark: the measures of a run, the aggregates (against a hand-computed
IQM), and a small grid that resumes, commits and reports. Needs the benchmark extra."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

need("rliable")
need("sb3_contrib")

from roller_racer.lab import benchmark  # noqa: E402
from roller_racer.lab.grid import write_json  # noqa: E402

from numpy_oracle import periodic_kx, stroke  # noqa: E402

SMALL = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"


def test_time_to_a_threshold_is_the_first_evaluation_at_or_above_it():
    bound = 2.0
    history = [
        {"timesteps": 100, "train_seconds": 1.0, "steady_speed": 1.0},
        {"timesteps": 200, "train_seconds": 2.0, "steady_speed": 1.9},  # 0.95 exactly
        {"timesteps": 300, "train_seconds": 3.0, "steady_speed": 1.5},
        {"timesteps": 400, "train_seconds": 4.5, "steady_speed": 1.99},  # 0.995
    ]
    t = benchmark.time_to(history, bound)
    assert t["0.95"] == {"steps": 200, "seconds": 2.0}
    assert t["0.99"] == {"steps": 400, "seconds": 4.5}
    assert benchmark.time_to(history[:3], bound)["0.99"] is None


def run(seed: int, score: float, reached: bool) -> dict:
    return {
        "seed": seed,
        "budget": 1000,
        "best_score": score,
        "bound": 2.0,
        # the best reward rate (1.2 + seed / 10) is not the last one
        "evaluations": [
            {"reward_rate": 1.0},
            {"reward_rate": 1.2 + seed / 10},
            {"reward_rate": 0.1},
        ],
        "train_seconds": 10.0 + seed,
        "time_to": {
            "0.95": {"steps": 100 * (seed + 1), "seconds": float(seed + 1)} if reached else None,
            "0.99": None,
        },
    }


def test_the_aggregates_against_a_hand_computed_iqm():
    scores = [0.2, 0.97, 0.99, 1.0, 0.5, 0.96, 0.999, 0.3]
    runs = [run(i, s, s >= 0.95) for i, s in enumerate(scores)]
    s = benchmark.summarise(runs, reps=500)
    middle = sorted(scores)[2:6]  # eight runs: drop two at each end
    assert s["iqm"] == pytest.approx(np.mean(middle), abs=1e-12)
    assert s["ci"][0] <= s["iqm"] <= s["ci"][1]
    assert s["median"] == pytest.approx(np.median(scores))
    assert s["min"] == 0.2 and s["max"] == 1.0
    assert s["above_0.95"] == pytest.approx(5 / 8)
    # time to 0.95: the median of the five runs that reached it (seeds 1, 2, 3, 5, 6)
    assert s["median_seconds_to"]["0.95"] == pytest.approx(np.median([2, 3, 4, 6, 7]))
    assert s["median_seconds_to"]["0.99"] is None and s["reached"]["0.99"] == 0
    # the best reward rates are 1.2 + seed / 10 over a bound of 2: seeds 0-7, median 1.55 / 2
    assert s["reward_median"] == pytest.approx(1.55 / 2)
    # the interval is the same whatever drew from numpy's global random state before (rliable
    # resamples from it), and the global state goes on as if the bootstrap had not run
    np.random.seed(7)  # noqa: NPY002 (the legacy global state is what rliable draws from)
    first = np.random.random()  # noqa: NPY002
    np.random.seed(7)  # noqa: NPY002
    again = benchmark.summarise(runs, reps=500)
    assert np.random.random() == first  # noqa: NPY002
    np.random.random(1000)  # noqa: NPY002
    assert benchmark.summarise(runs, reps=500)["ci"] == again["ci"] == s["ci"]
    same = benchmark.summarise([run(i, 0.9, False) for i in range(5)], reps=200)
    assert same["ci"] == pytest.approx([0.9, 0.9])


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
    assert benchmark.bound_of(kwargs) == pytest.approx(corner, rel=1e-7)


def _machines(text: str) -> dict[str, set[str]]:
    """The report's machine table: each machine with the entries measured on it."""
    rows = [r for r in text.splitlines() if r.startswith("| ") and " cores | " in r]
    return {
        machine: set(entries.split(", "))
        for machine, entries in (r.strip("| ").split(" | ") for r in rows)
    }


def test_the_iqm_of_each_column_is_rliables_iqm_of_that_column_alone():
    """The curves' bootstrap takes the IQM of every column in one pass
    (``grid.iqm_columns``); rliable's ``aggregate_iqm`` of each column alone is the oracle,
    for 1 to 12 runs, with ties and with the cut falling between equal scores."""
    from rliable import metrics

    from roller_racer.lab.grid import iqm_columns

    rng = np.random.default_rng(3)
    for n in range(1, 13):
        for x in (rng.normal(size=(n, 7)), rng.integers(0, 3, size=(n, 7)).astype(float)):
            want = [metrics.aggregate_iqm(x[:, [j]]) for j in range(x.shape[1])]
            np.testing.assert_allclose(iqm_columns(x), want, rtol=1e-12, atol=1e-15)


def test_a_small_grid_resumes_commits_and_reports(tmp_path, monkeypatch):
    # each run's robustness figures over 20 s, not 300 s: the runs are forked, so they see it
    monkeypatch.setitem(benchmark.ROBUSTNESS, "seconds", 20.0)
    monkeypatch.setitem(benchmark.ROBUSTNESS, "tail", 10.0)
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    for k, v in (("user.email", "t@t"), ("user.name", "t")):
        subprocess.run(["git", "-C", str(tmp_path), "config", k, v], check=True)
    results, report = tmp_path / "results", tmp_path / "docs" / "benchmark.md"
    argv = ["--algos", "ppo,a2c", "--seeds", "0-1", "--set", SMALL]
    argv += ["--results", str(results), "--runs-dir", str(tmp_path / "runs")]
    argv += ["--report", str(report), "--robustness-vehicles", "2"]
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        summary = benchmark.main([*argv, "--commit"])
        files = sorted(results.glob("*/seed_*.json"))
        assert [f.relative_to(results).as_posix() for f in files] == [
            "a2c/seed_0.json",
            "a2c/seed_1.json",
            "ppo/seed_0.json",
            "ppo/seed_1.json",
        ]
        log = subprocess.run(["git", "log", "--format=%s"], capture_output=True, text=True)
        assert sorted(log.stdout.split("\n")[:-1]) == [
            f"benchmark: {e} seed {s}" for e in ("a2c", "ppo") for s in (0, 1)
        ]
        r = json.loads(files[2].read_text())
        assert r["entry"] == "ppo" and r["seed"] == 0 and r["eval_seed"] != 0
        assert r["overrides"] == SMALL and r["budget"] == 2048
        assert [e["timesteps"] for e in r["evaluations"]] == [1024, 2048]
        for e in r["evaluations"]:
            assert e["score"] == pytest.approx(e["steady_speed"] / r["bound"])
            assert 0 < e["train_seconds"] <= e["wall_seconds"]
        assert r["best_score"] == pytest.approx(r["best_steady_speed"] / r["bound"])
        rob = r["robustness"]
        assert rob["vehicles"] == 2 and rob["spread"] == 0.1 and rob["summary"]["n"] <= 2
        assert set(summary) == {"ppo", "a2c"} and summary["ppo"]["seeds"] == 2
        text = report.read_text()
        assert "| ppo | 2 | 2,048 |" in text and "| a2c | 2 | 2,048 |" in text
        med = np.median(
            [json.loads(f.read_text())["robustness"]["summary"]["median"] for f in files[2:]]
        )
        assert summary["ppo"]["robustness"]["median"] == pytest.approx(med)
        for png in ("profiles.png", "steps.png", "seconds.png"):
            assert (report.parent / "benchmark" / png).stat().st_size > 1000
        # resuming: nothing is run again; a lost result is run again, alone
        before = {f: f.stat().st_mtime_ns for f in files}
        files[0].unlink()
        benchmark.main(argv)
        after = {f: f.stat().st_mtime_ns for f in files}
        assert files[0].is_file() and after[files[0]] != before[files[0]]
        assert all(after[f] == before[f] for f in files[1:])
        # one machine is named once; runs from two are grouped by machine, entry by entry
        here = benchmark.machine()
        mine = f"{here['cpu']}, {here['cores']} cores"
        assert _machines(report.read_text()) == {mine: {"ppo", "a2c"}}
        moved = json.loads(files[0].read_text())
        moved["machine"]["cpu"] = "Another CPU"
        files[0].write_text(json.dumps(moved))
        benchmark.main([*argv, "--report-only"])
        text = report.read_text()
        other = f"Another CPU, {moved['machine']['cores']} cores"
        assert _machines(text) == {mine: {"ppo", "a2c"}, other: {"a2c"}}
        # what a person wrote outside the marked sections survives a new report, in its place
        kept = "## What mattered\n\nNotes a person wrote.\n\n- one\n- two\n"
        report.write_text(text.replace("## Runs", kept + "\n## Runs"))
        benchmark.main([*argv, "--report-only"])
        new = report.read_text()
        assert new.count("## What mattered") == 1 and kept + "\n## Runs" in new
        assert new.replace(kept + "\n", "") == text
    finally:
        os.chdir(cwd)


def test_bad_grid_arguments_are_user_errors(capsys):
    from roller_racer.lab import cli

    assert cli.main(["benchmark", "--algos", "dqn"]) == 2
    assert "unknown dqn" in capsys.readouterr().err
    assert cli.main(["benchmark", "--seeds", "a-b"]) == 2
    assert "--seeds" in capsys.readouterr().err


def test_a_grid_of_runs_shorter_than_an_evaluation_interval_reports(tmp_path):
    """A budget below eval.every (issue #59: ``--set total_timesteps=8192`` crashed the
    report on ``max()`` of no evaluations): the run has no evaluation during training, its
    result file keeps the last model's evaluation, and the report scores the run by it."""
    results, report = tmp_path / "results", tmp_path / "benchmark.md"
    sets = "total_timesteps=512,num_envs=2,eval.seconds=20,eval.tail=10"  # eval.every: 50k
    # the grid's run and report, in this process (the grid's scheduling is tested above)
    path = benchmark.run_one("ppo", 0, str(results), str(tmp_path / "runs"), sets, 0)
    summary = benchmark.write_report(results, report)
    r = json.loads(path.read_text())
    final = r["final_evaluation"]
    assert r["evaluations"] == [] and final["timesteps"] == r["budget"] == 512
    assert final["score"] == pytest.approx(final["steady_speed"] / r["bound"])
    assert r["best_score"] == pytest.approx(r["final_score"]) == pytest.approx(final["score"])
    assert r["time_to"] == {"0.95": None, "0.99": None}
    s = summary["ppo"]
    assert s["median"] == pytest.approx(final["score"])
    assert s["reward_median"] == pytest.approx(final["reward_rate"] / r["bound"])
    assert f"| ppo | 1 | 512 | {final['score']:.3f} " in report.read_text()
    assert (tmp_path / "benchmark" / "steps.png").stat().st_size > 1000


def _failed_run(entry: str, seed: int, bound: float = 2.0) -> dict:
    """A run that never moved forward: every evaluation's steady speed negative."""
    evals = [
        {"timesteps": t, "train_seconds": t / 100, "steady_speed": -0.1, "reward_rate": -0.05}
        for t in (100, 200)
    ]
    return {
        "env": "RollerRacer-v0",
        "backend": "sb3",
        "entry": entry,
        "seed": seed,
        "budget": 200,
        "bound": bound,
        "best_score": -0.05,
        "final_score": -0.05,
        "train_seconds": 2.0,
        "time_to": {"0.95": None, "0.99": None},
        "evaluations": [{**e, "score": e["steady_speed"] / bound} for e in evals],
        "machine": {"cpu": "A CPU", "cores": 2},
        "robustness": None,
    }


def test_the_report_of_entries_that_never_learned_or_have_no_runs(tmp_path, capsys):
    """The report's aggregates on an entry every seed of which failed to move (no threshold
    reached, no robustness figures) and on entries asked for with no result file: every
    figure of the failed entry is rendered (``not reached``, ``not measured``), and the
    entries without runs are left out; a result file with no evaluation at all is refused
    by name."""
    from roller_racer.lab import cli

    results, report = tmp_path / "results", tmp_path / "benchmark.md"
    for seed in (0, 1, 2):
        write_json(results / "ppo" / f"seed_{seed}.json", _failed_run("ppo", seed))
    (results / "a2c").mkdir()  # an entry whose runs all failed before writing a file
    summary = benchmark.write_report(results, report)
    assert set(summary) == {"ppo"}
    s = summary["ppo"]
    assert s["median"] == pytest.approx(-0.05) and s["above_0.95"] == 0.0
    assert s["median_seconds_to"] == {"0.95": None, "0.99": None}
    assert s["robustness"] is None and s["reward_median"] == pytest.approx(-0.05 / 2.0)
    row = next(r for r in report.read_text().splitlines() if r.startswith("| ppo | 3 |"))
    assert row.count("not reached") == 4 and "not measured" in row
    broken = {**_failed_run("ppo", 3), "evaluations": []}
    write_json(results / "ppo" / "seed_3.json", broken)
    argv = ["benchmark", "--report-only", "--algos", "ppo", "--results", str(results)]
    argv += ["--report", str(report)]
    assert cli.main(argv) == 2
    assert "ppo seed 3: its result file has no evaluation" in capsys.readouterr().err
