"""Writes the seeds' table of the teacher and its student on RollerRacerRandom-v0 into the
marked sections (``<!-- teacher-seeds -->``) of docs/robustness.md, docs/tasks.md and the
README, from
the committed result files.

    python training/experiments/tables.py
"""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "training" / "experiments" / "RollerRacerRandom-v0" / "ppo_teacher_student"
DOCS = [ROOT / "docs" / "robustness.md", ROOT / "docs" / "tasks.md", ROOT / "README.md"]
MARK = "teacher-seeds"


def table() -> str:
    rows = [
        "| seed | median | 10th percentile | its range over 8 replicas | worst | CVaR 10% "
        "| Table II |",
        "|---:|---:|---:|---|---:|---:|---:|",
    ]
    for path in sorted(RESULTS.glob("seed*.json")):
        r = json.loads(path.read_text())
        s = r["summary"]["agent"]
        assert r["env"] == "RollerRacerRandom-v0" and r["reported"]["replicas"] == 8, path
        p10 = s["replicas"]["p10"]
        rows.append(
            f"| {r['seed']} | {s['median']:.3f} | {s['p10']:.3f} | {p10['min']:.3f}-"
            f"{p10['max']:.3f} | {s['worst']:.3f} | {s['cvar10']:.3f} | {r['table_ii']:.4f} |"
        )
    return "\n".join(rows)


def main() -> None:
    pattern = re.compile(rf"(<!-- {MARK} -->\n).*?(\n?<!-- /{MARK} -->)", re.S)
    for doc in DOCS:
        text = doc.read_text()
        new, n = pattern.subn(lambda m: m.group(1) + table() + "\n<!-- /" + MARK + " -->", text)
        assert n == 1, f"{doc}: no {MARK} section"
        doc.write_text(new)


if __name__ == "__main__":
    main()
