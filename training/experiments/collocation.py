"""The teacher's students at +-10% against the larger of each vehicle's closed-form and
collocation bounds (issue #27 item 3; ``roller-racer robustness --collocation``'s
measurement), with each vehicle's own stroke beside them.

The collocation optimum of each reported vehicle (reset seeds 0..63, the forward ones) is
solved once, vehicle by vehicle, into ``RollerRacerRandom-v0/collocation_bounds.json``
(resumable: a vehicle already there is not solved again); every family of agents is then
driven once and scored against those bounds, into ``<family>/collocation.json``.

    python training/experiments/collocation.py                      # the optimal extra
    python training/experiments/collocation.py ppo_teacher_waist    # one family
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import analysis
from roller_racer.lab import agents, robustness

ROOT = Path(__file__).resolve().parents[2]
AGENTS = ROOT / "training" / "agents"
OUT = ROOT / "training" / "experiments" / "RollerRacerRandom-v0"
BOUNDS = OUT / "collocation_bounds.json"
#: the reported vehicles, as ``roller-racer robustness`` reports them
SPREAD, VEHICLES, SEED, MIN_BOUND = 0.1, 64, 0, 0.1
FAMILIES = ("ppo_teacher_student", "ppo_teacher_waist")


def collocation_bounds(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Each reported vehicle's best stroke and, where it is forward, its collocation optimum
    over every periodic gait (``analysis.optimal_gait``), solved once into BOUNDS."""
    data: dict[str, Any] = json.loads(BOUNDS.read_text()) if BOUNDS.is_file() else {}
    data.setdefault("env", "RollerRacerRandom-v0")
    data.setdefault("backend", "casadi")
    data.setdefault("reported", {"spread": SPREAD, "vehicles": VEHICLES, "seed": SEED})
    rows: dict[str, Any] = data.setdefault("vehicles", {})
    params = robustness.draw(SPREAD, VEHICLES, SEED, env_kwargs)
    strokes = analysis.best_strokes(params, env_kwargs)
    limits, dynamics = env_kwargs.get("limits"), env_kwargs.get("dynamics", "derived")
    for i, (p, s) in enumerate(zip(params, strokes, strict=True)):
        key = str(SEED + i)
        if key in rows:
            continue
        row: dict[str, Any] = {"stroke": s["speed"], "collocation": None, "period": None}
        if s["speed"] >= MIN_BOUND:
            g = analysis.optimal_gait(p, limits, dynamics)
            row |= {"collocation": g.speed, "period": g.period, "binding": list(g.binding)}
        rows[key] = row
        BOUNDS.write_text(json.dumps(data, indent=1) + "\n")
        print(f"vehicle {key}: stroke {s['speed']:.4f}, collocation {row['collocation']}")
    return data


def measure(family: str, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any] | None:
    """Drives the committed seeds of ``family`` (and each vehicle's own stroke) on the
    reported vehicles; scores them against the larger bound; writes <family>/collocation.json."""
    folders = sorted((AGENTS / family).glob("RollerRacerRandom-v0_*"))
    if not folders:
        return None
    policies: dict[str, analysis.Policy] = {}
    for folder in folders:
        policy, env_kwargs = agents.load(folder)[:2]
        policies[f"seed{int(folder.name.rsplit('_', 1)[1]) - 1}"] = policy
    assert env_kwargs is not None
    rows = collocation_bounds(env_kwargs)["vehicles"]
    res = robustness.evaluate(policies, SPREAD, VEHICLES, SEED, env_kwargs=env_kwargs)
    forward = [r for r in res["table"] if r["forward"]]
    bound = np.array(
        [max(r["bound_stroke"], rows[str(r["reset_seed"])]["collocation"] or 0) for r in forward]
    )
    data = {
        "env": "RollerRacerRandom-v0",
        "backend": "sb3",
        "algo": family,
        "reported": {"spread": SPREAD, "vehicles": VEHICLES, "seed": SEED},
        "bound": "best stroke and collocation",
        "no_forward": res["no_forward"],
        "summary": {},
        "scores": {},
    }
    for name in [*policies, "own_stroke"]:
        scores = np.array([r[name]["speed"] for r in forward]) / bound
        data["summary"][name] = robustness.summary(scores)
        data["scores"][name] = {
            str(r["reset_seed"]): float(x) for r, x in zip(forward, scores, strict=True)
        }
    (OUT / family / "collocation.json").write_text(json.dumps(data, indent=2) + "\n")
    for name, s in data["summary"].items():
        print(family, name, {k: round(v, 3) for k, v in s.items()}, flush=True)
    return data


def main(argv: list[str]) -> None:
    for family in argv or FAMILIES:
        measure(family)


if __name__ == "__main__":
    main(sys.argv[1:])
