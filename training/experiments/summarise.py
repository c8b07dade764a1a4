"""Writes one small result file of a training run on a task: its config, its training
metrics' headline figures and its robustness summary on the reported vehicles.

    python training/experiments/summarise.py RUN_DIR ROBUSTNESS_DIR OUT.json [TABLE_II_DIR]

TABLE_II_DIR: the run's ``roller-racer robustness --spread 0 --vehicles 1`` (Table II
itself), whose score is added as ``table_ii``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import yaml


def main(run: str, rob: str, out: str, table_ii: str | None = None) -> None:
    cfg = yaml.safe_load((Path(run) / "config.yaml").read_text())
    r = json.loads((Path(rob) / "robustness.json").read_text())
    if (Path(run) / "metrics.json").is_file():  # a roller-racer train run
        metrics = json.loads((Path(run) / "metrics.json").read_text())
        data = {
            "env": metrics.get("env", "RollerRacer-v0"),
            "backend": "sb3",
            "algo": metrics["algo"],
            "seed": metrics["seed"],
            "config": cfg,
            "total_timesteps": metrics["total_timesteps"],
            "train_seconds": metrics["train_seconds"],
            "select": metrics["select"],
            "best_score_on_selection_vehicles": metrics["best_score"],
        }
    else:  # a teacher and its student (roller-racer teacher): nothing is selected
        training = json.loads((Path(run) / "training.json").read_text())
        data = {
            "env": training["env"],
            "backend": "sb3",
            "algo": cfg["algo"],
            "seed": training["seed"],
            "config": cfg,
            "teacher_episodes": cfg["teacher"]["episodes"],
            "total_timesteps": cfg["teacher"]["episodes"] * 15000,
            "teacher_seconds": training["teacher_seconds"],
            "train_seconds": training["seconds"],
            "select": None,
        }
    data |= {
        "reported": {
            k: r[k] for k in ("spread", "vehicles", "seed", "seconds", "tail", "min_bound")
        }
        | {"replicas": r["replicas"], "noise": r["noise"], "no_forward": r["no_forward"]},
        "summary": r["summary"],
    }
    if table_ii is not None:
        nominal = json.loads((Path(table_ii) / "robustness.json").read_text())
        assert nominal["spread"] == 0 and nominal["vehicles"] == 1, "not Table II alone"
        data["table_ii"] = nominal["summary"]["agent"]["median"]
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(data, indent=2) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:5])
