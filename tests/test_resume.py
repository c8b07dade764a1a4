"""A training run survives its process (issue #58, item 1): ``roller-racer train`` killed
(SIGKILL) after a resume point and continued with ``train --resume RUN_DIR`` ends with the
same parameters as a run that was never killed, to the bit, and the same evaluations: PPO
with gSDE and VecNormalize's normalised rewards, SAC with its replay buffer of n-step
returns. The refusals of ``--resume`` are one line each."""

from __future__ import annotations

import json
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from roller_racer.lab import cli, resume
from roller_racer.lab import train as tr

#: small runs: PPO's point at 1024 steps of 2048, SAC's at 400 of 800 (with gSDE for PPO,
#: VecNormalize's reward normalisation, and SAC's n-step replay buffer, as configured)
RUNS = {
    "ppo": (
        "total_timesteps=2048,num_envs=2,hyperparams.n_steps=256,hyperparams.batch_size=64,"
        "checkpoint_every=1024,eval.every=512,eval.seconds=4,eval.tail=2",
        1024,
    ),
    "sac": (
        "total_timesteps=800,num_envs=2,hyperparams.learning_starts=100,checkpoint_every=400,"
        "eval.every=200,eval.seconds=4,eval.tail=2",
        400,
    ),
}


def _argv(algo: str, runs: Path, name: str) -> list[str]:
    sets, _ = RUNS[algo]
    return [
        "train", "--algo", algo, "--seed", "3", "--runs-dir", str(runs), "--run-name", name,
        "--set", sets, "--no-progress-bar",
    ]  # fmt: skip


def _killed_after_point(algo: str, runs: Path, name: str) -> None:
    """``roller-racer train`` in a process of its own, SIGKILLed once its resume point is at
    the run's middle (wherever it is in the rollouts after it by then)."""
    cmd = [sys.executable, "-m", "roller_racer.lab.cli", *_argv(algo, runs, name)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    point = runs / name / resume.RESUME_FILE
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            if (
                point.is_file()
                and pickle.loads(point.read_bytes())["num_timesteps"] >= RUNS[algo][1]
            ):
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before it was killed"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert not (runs / name / "metrics.json").exists()


def same(x, y, where: str) -> None:
    """x and y are equal to the bit: tensors, and dicts and lists of them and of numbers."""
    if isinstance(x, torch.Tensor):
        assert isinstance(y, torch.Tensor) and torch.equal(x, y), where
    elif isinstance(x, dict):
        assert isinstance(y, dict) and x.keys() == y.keys(), where
        for k in x:
            same(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, list | tuple):
        assert len(x) == len(y), where
        for i, (u, v) in enumerate(zip(x, y, strict=True)):
            same(u, v, f"{where}[{i}]")
    else:
        assert x == y, where


@pytest.mark.parametrize("algo", list(RUNS))
def test_a_killed_run_resumed_ends_as_one_that_was_not(tmp_path, algo):
    runs = tmp_path / "runs"
    tr.main(_argv(algo, runs, "whole")[1:])
    _killed_after_point(algo, runs, "killed")
    assert cli.main(["train", "--resume", str(runs / "killed"), "--no-progress-bar"]) == 0
    cls = tr.algorithm_class(algo, "sb3")
    a = cls.load(runs / "whole" / "model.zip", device="cpu")
    b = cls.load(runs / "killed" / "model.zip", device="cpu")
    total = int(RUNS[algo][0].split(",")[0].split("=")[1])
    assert a.num_timesteps == b.num_timesteps >= total  # (SAC's rounds of 64 steps overshoot)
    # every parameter and every optimiser's state (SB3's get_parameters: the policy's state
    # dict and each optimiser's), to the bit
    pa, pb = a.get_parameters(), b.get_parameters()
    assert pa.keys() == pb.keys() and len(pa) >= 2
    for k in pa:
        same(pa[k], pb[k], k)
    ma, mb = (json.loads((runs / r / "metrics.json").read_text()) for r in ("whole", "killed"))
    speeds = [[e["steady_speed"] for e in m["evaluations"]] for m in (ma, mb)]
    assert speeds[0] == speeds[1] and len(speeds[0]) >= 3
    assert not (runs / "killed" / resume.RESUME_FILE).exists()  # complete: nothing to resume


def test_resume_refuses_what_it_cannot_continue(tmp_path, capsys):
    def refused(argv: list[str]) -> str:
        assert cli.main(["train", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        return err

    assert "not a run folder" in refused(["--resume", str(tmp_path / "nowhere")])
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(
        (Path(tr.__file__).parents[1] / "configs" / "ppo.yaml").read_text()
    )
    assert "no resume point" in refused(["--resume", str(run)])
    assert "drop --set, --seed" in refused(["--resume", str(run), "--set", "x=1", "--seed", "2"])
    (run / "metrics.json").write_text("{}")
    assert "is complete" in refused(["--resume", str(run)])
