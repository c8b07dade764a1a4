"""One result schema for the benchmarks of the tasks' records (issue #52 item 4).

Question: can the prototype's and the goal task's committed result files take the one
schema of ``roller_racer.lab.benchmark_task`` without re-running anything?

Answer: yes. The two modules wrote the time to their target under two names (the
prototype's ``time_to`` keyed by thresholds of the bound, the goal task's
``time_to_target``); both are the first evaluation (kept in each file) whose selection
statistic reached the record's target. This script recomputes ``time_to`` from each file's
own evaluations with ``benchmark_task.time_to``, checks that it is the value the file
recorded, and rewrites the file with the one name (``time_to``: ``{"<statistic> >=
<value>": ...}``). The prototype's "0.99" (never reported) stays in its evaluations.

    .venv/bin/python experiments/task-benchmark/migrate.py
"""

from __future__ import annotations

import json
from pathlib import Path

from roller_racer import files
from roller_racer.lab import benchmark_task as bt

ROOT = Path(__file__).resolve().parents[2]

for task, old_key in (("RollerRacerPrototype-v0", "0.95"), ("RollerRacerGoal-v0", None)):
    (key,) = bt.target_keys(task)
    for path in sorted((ROOT / bt.results_dir(task)).glob("*/seed_*.json")):
        r = json.loads(path.read_text())
        if "time_to_target" not in r and key in (r.get("time_to") or {}):
            print(f"{path.relative_to(ROOT)}: done already")
            continue
        old = r.pop("time_to_target") if old_key is None else r["time_to"][old_key]
        new = bt.time_to(task, r["evaluations"])
        assert new[key] == old, (path, old, new)
        r["time_to"] = new
        files.write_json(path, r)
        print(f"{path.relative_to(ROOT)}: time_to {new[key]}")
