"""Version 1's bound against collocation over every periodic gait (issue #52, item 3).

Question: is each vehicle's best waisted stroke (the kernel's ``bound_gait="waisted"``) a
bound no gait beats? Answer, on the 58 forward vehicles of ``RollerRacerRandom-v0``'s
held-out draw: collocation (CasADi and IPOPT, committed in
``training/experiments/RollerRacerRandom-v0/collocation_bounds.json``) beats it by at most
0.19% (vehicle 20), where it beats the best stroke by up to 2.27 times.

    .venv/bin/python experiments/task-versions/bound.py     # writes bound.json, bound.png
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from roller_racer import analysis, files
from roller_racer.lab.robustness import draw

HERE = Path(__file__).resolve().parent
COLLOCATION = HERE.parents[1] / "training/experiments/RollerRacerRandom-v0/collocation_bounds.json"


def main() -> None:
    coll = json.loads(COLLOCATION.read_text())
    rep = coll["reported"]
    params = draw(rep["spread"], rep["vehicles"], rep["seed"], None)
    rows = []
    for i, p in enumerate(params):
        c = coll["vehicles"][str(i)]["collocation"]
        if c is None:
            continue  # no forward gait: the task draws such a vehicle again
        t = time.perf_counter()
        o = analysis.optimal_waisted_stroke(p)
        rows.append(
            {
                "vehicle": i,
                "collocation": c,
                "stroke": o["stroke_speed"],
                "waisted": o["speed"],
                "rate": o["rate"],
                "waist": o["waist"],
                "seconds": time.perf_counter() - t,
            }
        )
    w = np.array([r["waisted"] / r["collocation"] for r in rows])
    s = np.array([r["stroke"] / r["collocation"] for r in rows])
    out = {
        "env": "RollerRacerRandom-v1",
        "backend": "kernel",
        "vehicles": len(rows),
        "waisted_over_collocation": {"min": float(w.min()), "max": float(w.max())},
        "stroke_over_collocation": {"min": float(s.min()), "max": float(s.max())},
        "seconds_median": float(np.median([r["seconds"] for r in rows])),
        "rows": rows,
    }
    files.write_json(HERE / "bound.json", out)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    c = np.array([r["collocation"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.semilogx(c, s, "o", mfc="none", label="best stroke (version 0)")
    ax.semilogx(c, w, ".", label="best waisted stroke (version 1)")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("collocation optimum (m/s)")
    ax.set_ylabel("bound / collocation")
    ax.set_title("58 vehicles of RollerRacerRandom's held-out draw")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / "bound.png", dpi=120)
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))


if __name__ == "__main__":
    main()
