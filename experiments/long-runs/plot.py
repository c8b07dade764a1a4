"""Resident memory and open file descriptors over the two soak runs (soak-step.json,
soak-mix.json, written by ``roller-racer soak --json``) -> soak.png.

    .venv/bin/python experiments/long-runs/plot.py
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
RUNS = {
    "soak-step.json": "stepping, 4096 envs, auto-reset",
    "soak-mix.json": "with resets, renders, set_state; 256 envs",
}


def main() -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 5.5), sharex="col")
    for col, (name, label) in enumerate(RUNS.items()):
        res = json.loads((HERE / name).read_text())
        steps = [x["steps"] for x in res["samples"]]
        rss, fds = res["rss_mib"], res["fds"]
        axes[0, col].plot(steps, [x["rss_mib"] for x in res["samples"]], lw=1)
        axes[0, col].set_ylabel("resident memory (MiB)")
        axes[0, col].set_title(
            f"{label}\n{res['env_steps']:.2g} steps, "
            f"{res['steps_per_second'] / 1e6:.2f} M steps/s; slope "
            f"{rss['slope_per_1e7_steps']:+.3f} MiB / 1e7 steps",
            fontsize=9,
        )
        lo = min(x["rss_mib"] for x in res["samples"])
        axes[0, col].set_ylim(lo - 1, lo + 3)
        axes[1, col].plot(steps, [x["fds"] for x in res["samples"]], lw=1)
        axes[1, col].set(
            xlabel="env steps",
            ylabel="open file descriptors",
            ylim=(0, 2 * fds["end"] + 1),
        )
    fig.tight_layout()
    fig.savefig(HERE / "soak.png", dpi=110)


if __name__ == "__main__":
    main()
