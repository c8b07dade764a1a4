"""Reproduce the paper's Fig. 3 (k_x against alpha for N = 1, 3, 5 at T = 1) and set the
model's k_x beside the prototype's measured speeds (the paper's Section IV).

    roller-racer reproduce [--out docs]      (the ``train`` extra: matplotlib)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roller_racer import (
    analysis,  # noqa: E402
    files,
)
from roller_racer.lab.cli import output_dir, parse_dataclass  # noqa: E402

#: The paper's Section IV: (N, alpha, measured speed in m/s), T = 1.
EXPERIMENTS = [(5, 0.3, 0.13), (5, 0.5, 0.35), (1, 0.27, 0.077)]


@dataclass
class Args:
    out: str = "docs"
    """directory for fig3.png and experiments.md"""
    points: int = 200
    """amplitudes per curve"""
    alpha_max: float = 1.0
    """largest amplitude plotted (rad)"""
    period: float = 1.0
    """period T of the gaits (s)"""


def main(argv: list[str] | None = None) -> dict:
    args = parse_dataclass(Args, argv, __doc__)
    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    alphas = np.linspace(args.alpha_max / args.points, args.alpha_max, args.points)

    start = time.perf_counter()
    curves = {N: analysis.kx_curve(alphas, N, args.period) for N in (1, 3, 5)}
    sweep = time.perf_counter() - start
    print(f"Fig. 3 sweep: 3 x {args.points} values of k_x in {sweep * 1e3:.0f} ms")

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for N, k in curves.items():
        line = ax.plot(alphas, k, label=f"N = {N}")[0]
        i = int(np.argmax(k))
        ax.plot(alphas[i], k[i], "o", color=line.get_color(), ms=4)
    for N, a, v in EXPERIMENTS:
        ax.plot(a, v, "kx", ms=7, mew=1.5)
        ax.annotate(
            f"measured, N = {N}", (a, v), textcoords="offset points", xytext=(6, -10), fontsize=7
        )
    ax.axvline(0.8, color="0.6", lw=0.8, ls="--")
    ax.text(
        0.805,
        0.05,
        "prototype's phi_max",
        fontsize=7,
        va="bottom",
        transform=ax.get_xaxis_transform(),
    )
    ax.set_xlabel("alpha (rad)")
    ax.set_ylabel("k_x (m/s)")
    ax.set_title(f"Drift speed of the family (5), T = {args.period:g} s (derived dynamics)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    files.save(out / "fig3.png", lambda p: fig.savefig(p))
    plt.close(fig)

    rows = []
    for N, a, measured in EXPERIMENTS:
        derived = analysis.periodic_speed(a, N, args.period)
        printed = analysis.periodic_speed(a, N, args.period, dynamics="printed")
        rows.append((N, a, measured, derived, printed))
    table = [
        "| N | alpha (rad) | measured (m/s) | k_x derived (m/s) | k_x printed eq. (3) (m/s) |",
        "|---:|---:|---:|---:|---:|",
    ]
    table += [f"| {N} | {a:g} | {m:.3f} | {d:.3f} | {p:.3f} |" for N, a, m, d, p in rows]
    text = "\n".join(table) + "\n"
    files.write_text(out / "experiments.md", text)
    print(text)
    best = {N: (float(alphas[int(np.argmax(k))]), float(np.max(k))) for N, k in curves.items()}
    for N, (a_best, k_best) in best.items():
        print(f"N = {N}: largest k_x {k_best:.3f} m/s at alpha = {a_best:.3f} rad")
    print(f"wrote {out / 'fig3.png'} and {out / 'experiments.md'}")
    return {"sweep_seconds": sweep, "rows": rows, "best": best}


if __name__ == "__main__":
    main()
