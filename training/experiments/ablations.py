"""Two ablations of the teacher and its student on RollerRacerRandom-v0 (seed 0's agent),
measured on the 64 reported vehicles (reset seeds 0..63) as ``roller-racer robustness``
measures: each writes a small result file into RollerRacerRandom-v0/ablations/.

- ``teacher_from_rest``: the teacher itself, handed each vehicle's parameters (privileged:
  not a deployable policy), its stroke driven from rest;
- ``student_clipped_targets``: the student fitted to the teacher's strokes after clipping to
  the drive's limits (amplitude, rate), as the adaptive stroke's identifier is, instead of
  to its unclipped actions; the same vehicles, windows and fit otherwise, no snap.

    python training/experiments/ablations.py
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from stable_baselines3 import PPO

from roller_racer import analysis
from roller_racer.lab import robustness, teacher

ROOT = Path(__file__).resolve().parents[2]
AGENT = ROOT / "training" / "agents" / "ppo_teacher_student" / "RollerRacerRandom-v0_1"
OUT = ROOT / "training" / "experiments" / "RollerRacerRandom-v0" / "ablations"
ENV = {"action_mode": "velocity"}
VEHICLES, SPREAD = 64, 0.1


def write(name: str, policy: analysis.Policy, what: str) -> None:
    res = robustness.evaluate({"agent": policy}, SPREAD, VEHICLES, env_kwargs=ENV, gaits=False)
    s = res["summary"]["agent"]
    summary = {k: s[k] for k in ("median", "p10", "worst", "cvar10", "mean", "n")}
    data = {
        "env": teacher.ENV_ID,
        "backend": "sb3",
        "algo": f"{teacher.ALGO}:{name}",
        "seed": 0,
        "what": what,
        "reported": {"spread": SPREAD, "vehicles": VEHICLES, "seed": 0},
        "summary": summary,
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{name}.json").write_text(json.dumps(data, indent=2) + "\n")
    print(name, {k: round(v, 3) for k, v in summary.items()}, flush=True)


def main() -> None:
    torch.set_num_threads(1)
    model = PPO.load(AGENT / "teacher.zip", device="cpu")
    # the teacher on the reported vehicles, told each one's parameters
    params = robustness.draw(SPREAD, VEHICLES, 0, ENV)
    gait = teacher.from_rest(model, params, SPREAD, ENV)
    write("teacher_from_rest", gait, "the teacher's stroke per vehicle, from its parameters")
    policy = teacher.clipped_student(AGENT, model)
    write("student_clipped_targets", policy, "the student fitted to the clipped strokes, no snap")


if __name__ == "__main__":
    main()
