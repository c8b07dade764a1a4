"""The drift a hinge offset causes (issue #28, item 2): docs/prototype.md's table and figure.

The paper's Fig. 5 and 7 gaits (family (5): N = 5, alpha = 0.3 and N = 1, alpha = 0.27;
T = 1 s), driven open loop in position mode on a hinge whose zero is off by 0, 0.01 (the
prototype's average, section IV) and 0.02 rad, from rest: the trajectories of P over 40 s,
and, per offset, the heading turned per period and the circle's radius, measured in the env
and predicted by the paper's periodic solution with phi0 = the offset
(``analysis.periodic_regime``).

    python training/prototype_study.py            # writes docs/prototype.md's sections
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roller_racer import NSharpGait, RollerRacerEnv, analysis  # noqa: E402
from roller_racer.sections import fill_page  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GAITS = {"Fig. 5": (0.3, 5), "Fig. 7": (0.27, 1)}  # (alpha, N), T = 1 s
OFFSETS = (0.0, 0.01, 0.02)
T = 1.0


def drive(alpha: float, n: int, offset: float, seconds: float) -> dict[str, np.ndarray]:
    """P's path and the heading at each step of the open-loop gait from rest."""
    env = RollerRacerEnv(action_mode="position", reset_noise_scale=0.0, phi_offset=offset)
    env.reset(seed=0)
    dt = env.dt
    gait = NSharpGait(alpha, n, T, dt=dt)
    phi_max = env.limits.phi_max
    steps = round(seconds / dt)
    targets = gait.phi(np.arange(1, steps + 1) * dt) / phi_max
    path = np.zeros((steps + 1, 3))
    for k, a in enumerate(targets):
        s = env.state_dict()
        path[k] = s["x"], s["y"], s["psi"]
        env.step(np.array([a]))
    s = env.state_dict()
    path[-1] = s["x"], s["y"], s["psi"]
    return {"x": path[:, 0], "y": path[:, 1], "psi": path[:, 2], "dt": np.array(dt)}


def measured(run: dict[str, np.ndarray], periods: int = 10) -> tuple[float, float]:
    """The heading turned per period and the radius, over the last ``periods`` periods."""
    per = round(T / float(run["dt"]))
    i1 = len(run["psi"]) - 1
    i0 = i1 - periods * per
    turn = (run["psi"][i1] - run["psi"][i0]) / periods
    last = i1 - per
    chord = np.hypot(run["x"][i1] - run["x"][last], run["y"][i1] - run["y"][last])
    radius = chord / (2 * abs(np.sin(turn / 2))) if turn != 0 else np.inf
    return float(turn), float(radius)


def _radius(r: float) -> str:
    return "straight" if not r < 1e6 else f"{r:.2f}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="of the figure's paths")
    ap.add_argument(
        "--settle", type=float, default=400.0, help="of the runs the table measures (s)"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "docs")
    args = ap.parse_args(argv)
    fig, axes = plt.subplots(1, len(GAITS), figsize=(11, 4.6))
    rows = []
    for ax, (name, (alpha, n)) in zip(axes, GAITS.items(), strict=True):
        for offset in OFFSETS:
            # the periodic solution attracts by 0.956 per period or slower: the table measures
            # the last periods of a long run, the figure shows the start of it
            run = drive(alpha, n, offset, max(args.settle, args.seconds))
            want = analysis.periodic_regime(alpha, n, T, phi0=offset)
            turn, radius = measured(run)
            shown = slice(0, round(args.seconds / float(run["dt"])) + 1)
            label = f"phi_offset = {offset:g} rad"
            if offset:
                label += f" (radius {radius:.1f} m)"
            ax.plot(run["x"][shown], run["y"][shown], lw=1.4, label=label)
            rows.append(
                f"| {name} | {alpha} | {n} | {offset:g} | {want['heading_turn']:.6f} | "
                f"{turn:.6f} | {_radius(want['radius'])} | {_radius(radius)} | "
                f"{want['kx']:.4f} |"
            )
        ax.set_title(f"{name}'s gait: N = {n}, alpha = {alpha} rad, T = 1 s, {args.seconds:g} s")
        ax.set_xlabel("x of P (m)")
        ax.set_ylabel("y of P (m)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle("Open-loop family (5) gaits in position mode on a hinge whose zero is off")
    fig.tight_layout()
    figures = args.out / "prototype"
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "drift.png", dpi=110)
    plt.close(fig)
    table = "\n".join(
        [
            "| gait | alpha (rad) | N | phi_offset (rad) | turn per period, predicted (rad) "
            "| measured | radius, predicted (m) | measured | k_x predicted (m/s) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
            *rows,
        ]
    )
    fill_page(
        args.out / "prototype.md",
        {"prototype-drift": table, "prototype-drift-figure": "![drift](prototype/drift.png)"},
    )
    print(table)


if __name__ == "__main__":
    main()
