"""The three seeds of the teacher's student at +-10% against the larger of each vehicle's
closed-form and collocation bounds (issue #27 item 3; ``roller-racer robustness
--collocation``'s measurement, the collocation solved once for all three), with each
vehicle's own stroke beside them. Writes RollerRacerRandom-v0/ppo_teacher_student/
collocation.json.

    python training/experiments/collocation.py     # the optimal extra; 15-30 minutes
"""

from __future__ import annotations

import json
from pathlib import Path

from roller_racer import adaptive, analysis, robustness

ROOT = Path(__file__).resolve().parents[2]
AGENTS = ROOT / "training" / "agents" / "ppo_teacher_student"
OUT = ROOT / "training" / "experiments" / "RollerRacerRandom-v0" / "ppo_teacher_student"


def main() -> None:
    policies: dict[str, analysis.Policy] = {}
    env_kwargs = None
    for i in (1, 2, 3):
        policy, _, env_kwargs = adaptive.load(AGENTS / f"RollerRacerRandom-v0_{i}")
        policies[f"seed{i - 1}"] = policy
    res = robustness.evaluate(policies, 0.1, 64, env_kwargs=env_kwargs, collocation=True)
    keys = ("median", "p10", "worst", "cvar10", "mean", "n")
    data = {
        "env": "RollerRacerRandom-v0",
        "backend": "sb3",
        "algo": "ppo_teacher_student",
        "reported": {"spread": 0.1, "vehicles": 64, "seed": 0, "bound": res["bound_method"]},
        "no_forward": res["no_forward"],
        "summary": {name: {k: s[k] for k in keys} for name, s in res["summary"].items()},
    }
    (OUT / "collocation.json").write_text(json.dumps(data, indent=2) + "\n")
    for name, s in data["summary"].items():
        print(name, {k: round(v, 3) for k, v in s.items()}, flush=True)


if __name__ == "__main__":
    main()
