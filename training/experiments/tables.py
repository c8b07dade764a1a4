"""Writes the seeds' table of the teacher and its student on RollerRacerRandom-v0 into the
marked sections (``<!-- teacher-seeds -->``) of docs/robustness.md, docs/tasks.md and the
README, and its ablations' and +-20% tables (``<!-- teacher-ablations -->``,
``<!-- teacher-spread-0.2 -->``) into docs/robustness.md; the same two tables of the
waisted teacher (``<!-- waist-seeds -->``, ``<!-- waist-spread-0.2 -->``; its seeds' table
in the README too), and both families against the larger of the stroke and collocation
bounds (``<!-- teacher-collocation -->``), from the committed result files.

    python training/experiments/tables.py
"""

from __future__ import annotations

import json
from pathlib import Path

from roller_racer.sections import fill_page

ROOT = Path(__file__).resolve().parents[2]
TASK = ROOT / "training" / "experiments" / "RollerRacerRandom-v0"
RESULTS = TASK / "ppo_teacher_student"
WAIST = TASK / "ppo_teacher_waist"
DOCS = [ROOT / "docs" / "robustness.md", ROOT / "docs" / "tasks.md", ROOT / "README.md"]


def table(results: Path = RESULTS) -> str:
    rows = [
        "| seed | median | 10th percentile | its range over 8 replicas | worst | CVaR 10% "
        "| Table II |",
        "|---:|---:|---:|---|---:|---:|---:|",
    ]
    for path in sorted(results.glob("seed*.json")):  # at +-10%, with 8 replicas
        r = json.loads(path.read_text())
        s = r["summary"]["agent"]
        assert r["env"] == "RollerRacerRandom-v0" and r["reported"]["replicas"] == 8, path
        p10 = s["replicas"]["p10"]
        rows.append(
            f"| {r['seed']} | {s['median']:.3f} | {s['p10']:.3f} | {p10['min']:.3f}-"
            f"{p10['max']:.3f} | {s['worst']:.3f} | {s['cvar10']:.3f} | {r['table_ii']:.4f} |"
        )
    return "\n".join(rows)


def wider(results: Path = RESULTS) -> str:
    """The seeds at +-20% (beyond the training spread), with each vehicle's own stroke."""
    rows = [
        "| seed | median | 10th percentile | worst | CVaR 10% | own stroke: median; 10th pct |",
        "|---:|---:|---:|---:|---:|---|",
    ]
    for path in sorted(results.glob("spread0.2_seed*.json")):
        r = json.loads(path.read_text())
        assert r["env"] == "RollerRacerRandom-v0" and r["reported"]["spread"] == 0.2, path
        s, own = r["summary"]["agent"], r["summary"]["own_stroke"]
        rows.append(
            f"| {r['seed']} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{s['cvar10']:.3f} | {own['median']:.3f}; {own['p10']:.3f} |"
        )
    return "\n".join(rows)


def ablations() -> str:
    def load(path: Path) -> dict:
        r = json.loads(path.read_text())
        assert r["env"] == "RollerRacerRandom-v0" and r["reported"]["vehicles"] == 64, path
        return r

    seed0 = load(RESULTS / "seed0.json")
    rows = [
        ("the student (seed 0)", seed0["summary"]["agent"]),
        (
            "the teacher from rest, told the parameters",
            load(TASK / "ablations" / "teacher_from_rest.json")["summary"],
        ),
        (
            "the student fitted to clipped strokes",
            load(TASK / "ablations" / "student_clipped_targets.json")["summary"],
        ),
        ("each vehicle's own best stroke, tracked", seed0["summary"]["own_stroke"]),
        (
            "PPO with the env's action (`ppo_random.yaml`, seed 0)",
            load(TASK / "ppo_random" / "seed0.json")["summary"]["agent"],
        ),
    ]
    out = ["| policy | median | 10th percentile | worst | CVaR 10% |", "|---|---:|---:|---:|---:|"]
    for name, s in rows:
        out.append(
            f"| {name} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{s['cvar10']:.3f} |"
        )
    return "\n".join(out)


def collocation() -> str:
    """Both families' seeds against the larger of each vehicle's stroke and collocation
    bounds (``collocation.py``), with each vehicle's own best stroke."""
    rows = [
        "| policy | median | 10th percentile | worst | CVaR 10% |",
        "|---|---:|---:|---:|---:|",
    ]
    names = {RESULTS: "the stroke teacher's student", WAIST: "the waisted teacher's student"}
    own = None
    for results, name in names.items():
        r = json.loads((results / "collocation.json").read_text())
        assert r["bound"] == "best stroke and collocation" and r["reported"]["vehicles"] == 64
        for key, s in r["summary"].items():
            if key == "own_stroke":
                own = s
                continue
            rows.append(
                f"| {name}, {key.replace('seed', 'seed ')} | {s['median']:.3f} | "
                f"{s['p10']:.3f} | {s['worst']:.3f} | {s['cvar10']:.3f} |"
            )
    assert own is not None
    rows.append(
        f"| each vehicle's own best stroke, tracked | {own['median']:.3f} | {own['p10']:.3f} | "
        f"{own['worst']:.3f} | {own['cvar10']:.3f} |"
    )
    return "\n".join(rows)


def fill(doc: Path, mark: str, body: str) -> None:
    fill_page(doc, {mark: body})


def main() -> None:
    seeds = table()
    for doc in DOCS:
        fill(doc, "teacher-seeds", seeds)
    fill(ROOT / "docs" / "robustness.md", "teacher-ablations", ablations())
    fill(ROOT / "docs" / "robustness.md", "teacher-spread-0.2", wider())
    waist = table(WAIST)
    for doc in (ROOT / "docs" / "robustness.md", ROOT / "README.md"):
        fill(doc, "waist-seeds", waist)
    fill(ROOT / "docs" / "robustness.md", "waist-spread-0.2", wider(WAIST))
    fill(ROOT / "docs" / "robustness.md", "teacher-collocation", collocation())


if __name__ == "__main__":
    main()
