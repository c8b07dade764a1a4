"""The optimal-control bound, studied: its gait at the default limits, how it moves with each
limit (which one is worth buying), and the speed against control-cost front, with PPO
policies trained at two control-cost weights placed on it.

    python training/optimal_study.py [--out docs]

Writes <out>/optimal/*.png and <out>/optimal/study.json, and fills the tables of
<out>/optimal.md (its marked sections; the prose around them is written by people). Every bound is
solved by collocation (``analysis.optimal_gait``, CasADi) and set beside the kernel's closed
form (``analysis.optimal_stroke``) and the family (5) optimum under the same limits.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from roller_racer import Limits, analysis  # noqa: E402
from roller_racer.lab.cli import parse_dataclass  # noqa: E402
from roller_racer.optimal import OptimalGait  # noqa: E402
from roller_racer.sb3 import load_policy  # noqa: E402
from roller_racer.sections import fill_page  # noqa: E402

FACTORS = (0.5, 0.625, 0.75, 0.875, 1.0, 1.25, 1.5, 1.75, 2.0)
#: phi_max is swept only up to 1.2 rad: beyond about 1 rad the heading swings so far that
#: k_x turns erratic, and the S1 singularity is at 1.84 rad.
PHI_FACTORS = (0.5, 0.625, 0.75, 0.875, 1.0, 1.125, 1.25, 1.375, 1.5)
WEIGHTS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 7.0)


@dataclass
class Args:
    out: str = "docs"
    """directory for optimal.md and optimal/"""
    mesh: int = 200
    """collocation intervals of the sweeps (the default bound uses 400)"""
    agents: str = (
        "training/agents/ctrl1/ppo/RollerRacer-v0_1,training/agents/ctrl4/ppo/RollerRacer-v0_1"
    )
    """comma-separated agents (or runs) trained with a control cost, placed on the front"""
    seconds: float = 300.0
    """length of each measured run of an agent (s)"""
    tail: float = 100.0
    """the agents' figures are taken over the last `tail` seconds"""
    page_only: bool = False
    """only rewrite optimal.md from optimal/study.json"""


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_dataclass(Args, argv, __doc__)
    out = Path(args.out)
    if args.page_only:
        st = json.loads((out / "optimal" / "study.json").read_text())
        write_page(out / "optimal.md", st, args)
        return st
    (out / "optimal").mkdir(parents=True, exist_ok=True)
    study: dict[str, Any] = {"machine": f"{platform.processor() or platform.machine()}"}

    t0 = time.perf_counter()
    g = analysis.optimal_gait(mesh=400)
    seconds = time.perf_counter() - t0
    fam = analysis.optimize_family()
    closed = analysis.optimal_stroke()
    tracked = analysis.steady_speed(g.policy())
    print(f"default bound: {g.summary()} in {seconds:.1f} s; tracked in the env {tracked:.4f}")
    study["default"] = {
        "speed": g.speed,
        "objective": g.objective,
        "period": g.period,
        "binding": list(g.binding),
        "mesh": g.mesh,
        "solve_seconds": seconds,
        "closed_form_speed": closed["speed"],
        "family_optimum_speed": fam["speed"],
        "family_optimum": {k: fam[k] for k in ("N", "alpha", "T")},
        "tracked_steady_speed": tracked,
        "starts": g.starts,
    }
    plot_gait(out / "optimal" / "gait.png", g, fam)

    study["limits"] = sweep_limits(args.mesh)
    study["limits_mesh"] = args.mesh
    plot_limits(out / "optimal" / "limits.png", study["limits"])

    study["front"] = sweep_front(args.mesh)
    study["agents"] = [
        measure_agent(Path(a), args.seconds, args.tail) for a in args.agents.split(",") if a
    ]
    plot_front(out / "optimal" / "front.png", study["front"], study["agents"])

    (out / "optimal" / "study.json").write_text(json.dumps(study, indent=2))
    write_page(out / "optimal.md", study, args)
    print(f"wrote {out / 'optimal.md'}")
    return study


def sweep_limits(mesh: int) -> dict[str, list[dict[str, Any]]]:
    base = Limits()
    res: dict[str, list[dict[str, Any]]] = {}
    for name in ("phi_max", "phid_max", "phidd_max"):
        rows = []
        warm: OptimalGait | None = None
        for f in PHI_FACTORS if name == "phi_max" else FACTORS:
            lim = base.replace(**{name: getattr(base, name) * f})
            t0 = time.perf_counter()
            g = analysis.optimal_gait(limits=lim, mesh=mesh, warm_start=warm)
            warm = g
            s = analysis.optimal_stroke(limits=lim)
            fam = analysis.optimize_family(limits=lim)
            rows.append(
                {
                    "factor": f,
                    "value": getattr(lim, name),
                    "bound": g.speed,
                    "period": g.period,
                    "binding": list(g.binding),
                    "max_phi": float(np.abs(g.phi).max()),
                    "closed_form": s["speed"],
                    "closed_form_amplitude": s["amplitude"],
                    "family_optimum": fam["speed"],
                    "seconds": time.perf_counter() - t0,
                }
            )
            print(
                f"  {name} x {f:<5g}: bound {g.speed:.4f} (T {g.period:.3f} s, binds "
                f"{', '.join(g.binding)}), closed form {s['speed']:.4f}, family "
                f"{fam['speed']:.4f}",
                flush=True,
            )
        res[name] = rows
    return res


def sweep_front(mesh: int) -> list[dict[str, Any]]:
    rows = []
    warm: OptimalGait | None = None
    for w in WEIGHTS:
        g = analysis.optimal_gait(ctrl_cost_weight=w, mesh=mesh, warm_start=warm)
        warm = g
        s = analysis.optimal_stroke(ctrl_cost_weight=w)
        rows.append(
            {
                "weight": w,
                "speed": g.speed,
                "ctrl_cost": g.ctrl_cost,
                "reward_rate": g.reward_rate,
                "period": g.period,
                "binding": list(g.binding),
                "max_phid": float(np.abs(g.phid).max()),
                "stroke_reward_rate": s["reward_rate"],
                "stroke_speed": s["speed"],
                "stroke_rate": s["rate"],
            }
        )
        print(
            f"  ctrl_cost_weight {w:<4g}: speed {g.speed:.4f}, cost {g.ctrl_cost:.4f}, reward "
            f"rate {g.reward_rate:.4f} (best stroke {s['reward_rate']:.4f}), binds "
            f"{', '.join(g.binding) or 'none'}",
            flush=True,
        )
    return rows


def measure_agent(path: Path, seconds: float, tail: float) -> dict[str, Any]:
    """An agent's steady speed, mean reward per step, mean action^2 and the heading it
    turned over the tail, in the env it was trained in (its control cost included)."""
    cfg = yaml.safe_load((path / "config.yaml").read_text())
    env_kwargs = {k: v for k, v in cfg.get("env", {}).items() if v is not None}
    model = path / ("model.zip" if (path / "model.zip").exists() else "best_model.zip")
    vn = next(
        (path / n for n in ("vecnormalize.pkl", "best_vecnormalize.pkl") if (path / n).exists()),
        None,
    )
    policy = load_policy(str(model), str(vn) if vn else None, cfg["algo"], env_kwargs)
    run = analysis.rollout(policy, seconds, env_kwargs)
    k = int(round(tail / (run["t"][1] - run["t"][0])))
    w = float(env_kwargs.get("ctrl_cost_weight", 1e-4))
    phid_max = Limits().phid_max
    res = {
        "agent": str(path),
        "weight": w,
        "steady_speed": analysis.tail_speed(run, tail),
        "reward_rate": float(np.mean(run["reward"][-k:])),
        "mean_action_sq": float(np.mean(run["action"][-k:] ** 2)),
        "mean_rate_sq": float(np.mean((run["phid"][-k:] / phid_max) ** 2)),
        "heading_turned": float(run["psi"][-1] - run["psi"][-k]),
        "path_length_speed": float(
            np.sum(np.hypot(np.diff(run["x"][-k:]), np.diff(run["y"][-k:]))) / tail
        ),
    }
    print(
        f"  agent {path.name} (w = {w:g}): steady speed {res['steady_speed']:.3f} m/s, reward "
        f"rate {res['reward_rate']:.3f}, speed along its path {res['path_length_speed']:.3f}, "
        f"heading turned {res['heading_turned']:.1f} rad in {tail:g} s",
        flush=True,
    )
    return res


def plot_gait(path: Path, g: OptimalGait, fam: dict[str, Any]) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.4), dpi=110, sharex=True)
    t = np.linspace(0, g.period, 1000)
    w = 2 * np.pi / fam["T"]
    # the family optimum N = 0 (a sinusoid) with the same phase: rest at -alpha at t = 0
    f_phi = -fam["alpha"] * np.cos(w * t) if fam["N"] == 0 else None
    b, f = "C0", "C1"
    axes[0].plot(
        t, g.phi_at(t), lw=2, color=b, label=f"bound: k_x {g.speed:.4f} m/s, T {g.period:.4f} s"
    )
    if f_phi is not None:
        label = f"family (5) optimum: {fam['speed']:.4f} m/s, T {fam['T']:.4f} s"
        axes[0].plot(t, f_phi, lw=1.2, ls="--", color=f, label=label)
        axes[1].plot(t, fam["alpha"] * w * np.sin(w * t), lw=1.2, ls="--", color=f)
        axes[2].plot(t, fam["alpha"] * w * w * np.cos(w * t), lw=1.2, ls="--", color=f)
    axes[1].plot(g.t, g.phid, lw=2, color=b)
    axes[2].step(g.t[:-1], g.phidd, where="post", lw=2, color=b)
    for ax, name, lim in zip(
        axes,
        ("phi (rad)", "phid (rad/s)", "phidd (rad/s^2)"),
        g.limits.as_dict().values(),
        strict=True,
    ):
        ax.axhline(lim, color="0.6", lw=0.8, ls=":")
        ax.axhline(-lim, color="0.6", lw=0.8, ls=":")
        ax.set_ylabel(name)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[2].set_xlabel("t (s), one period")
    axes[0].set_title("The optimal-control bound at the default limits: the full stroke")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_limits(path: Path, lim: dict[str, list[dict[str, Any]]]) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), dpi=110, sharey=True)
    for ax, (name, rows) in zip(axes, lim.items(), strict=True):
        v = [r["value"] for r in rows]
        ax.plot(v, [r["bound"] for r in rows], "o-", lw=2, label="bound (collocation)")
        ax.plot(v, [r["closed_form"] for r in rows], "x--", label="best stroke (closed form)")
        ax.plot(v, [r["family_optimum"] for r in rows], "s:", ms=4, label="family (5) optimum")
        ax.axvline(getattr(Limits(), name), color="0.6", lw=0.8)
        ax.set_xlabel(name)
    axes[0].set_ylabel("k_x (m/s)")
    axes[0].legend(fontsize=7)
    fig.suptitle("The bound as one limit varies (the others at their defaults)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_front(path: Path, front: list[dict[str, Any]], agents: list[dict[str, Any]]) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    c = [r["ctrl_cost"] for r in front]
    s = [r["speed"] for r in front]
    axes[0].plot(c, s, "o-", lw=2, label="bound at each weight")
    for r in front:
        axes[0].annotate(
            f"{r['weight']:g}",
            (r["ctrl_cost"], r["speed"]),
            fontsize=7,
            textcoords="offset points",
            xytext=(4, -8),
        )
    for a in agents:
        axes[0].plot(a["mean_action_sq"], a["steady_speed"], "r*", ms=11)
        axes[0].annotate(
            f"PPO, w = {a['weight']:g}",
            (a["mean_action_sq"], a["steady_speed"]),
            fontsize=8,
            textcoords="offset points",
            xytext=(5, 5),
            color="r",
        )
    axes[0].set_xlabel("control cost per unit weight, mean a^2")
    axes[0].set_ylabel("steady speed k_x (m/s)")
    axes[0].set_title("Speed against control cost (labels: ctrl_cost_weight)")
    axes[0].legend(fontsize=8)
    w = [r["weight"] for r in front]
    axes[1].plot(w, [r["reward_rate"] for r in front], "o-", lw=2, label="bound (collocation)")
    axes[1].plot(w, [r["stroke_reward_rate"] for r in front], "x--", label="best stroke")
    full = front[0]
    axes[1].plot(
        w,
        [full["speed"] - x * full["ctrl_cost"] for x in w],
        ":",
        label="the full stroke at the limits",
    )
    for a in agents:
        axes[1].plot(a["weight"], a["reward_rate"], "r*", ms=11)
    axes[1].set_ylim(bottom=-0.1)
    axes[1].set_xlabel("ctrl_cost_weight")
    axes[1].set_ylabel("mean reward per step (m/s)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def elasticity(rows: list[dict[str, Any]]) -> float:
    """d ln(bound) / d ln(limit) at the default, from the neighbours of factor 1."""
    i = next(k for k, r in enumerate(rows) if r["factor"] == 1.0)
    lo, hi = rows[i - 1], rows[i + 1]
    return float(np.log(hi["bound"] / lo["bound"]) / np.log(hi["value"] / lo["value"]))


def _table(header: list[str], align: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def tables(st: dict[str, Any], args: Args) -> dict[str, str]:
    """The page's tables, by the name of their marked section in docs/optimal.md (the prose
    around them is written by people)."""
    d = st["default"]
    fam = d["family_optimum"]
    out: dict[str, str] = {}
    out["optimal-default"] = _table(
        ["quantity", "value"],
        ["---", "---:"],
        [
            ["machine", f"{st['machine']}, 2 cores"],
            ["k_x of the bound, collocation (m/s)", f"**{d['speed']:.4f}**"],
            [
                "collocation",
                f"{d['mesh']} intervals, {len(d['starts'])} starts, {d['solve_seconds']:.0f} s",
            ],
            ["period T (s)", f"{d['period']:.4f}"],
            ["binding", ", ".join(d["binding"])],
            ["closed form, `analysis.optimal_stroke` (m/s)", f"{d['closed_form_speed']:.6f}"],
            [
                "family (5) optimum",
                f"N = {fam['N']}, alpha = {fam['alpha']:.3f}, T = {fam['T']:.3f} s",
            ],
            [
                "its k_x (m/s), of the bound",
                f"{d['family_optimum_speed']:.4f}, {d['family_optimum_speed'] / d['speed']:.3f}",
            ],
            [
                "tracked through the env, last 100 s of 300 s (m/s)",
                f"{d['tracked_steady_speed']:.4f}",
            ],
        ],
    )
    rows = []
    for name, sweep in st["limits"].items():
        i = next((k for k, r in enumerate(sweep) if name not in r["binding"]), None)
        free = (
            [f"{sweep[i - 1]['value']:.4g}-{sweep[i]['value']:.4g}", f"{sweep[i]['bound']:.4f}"]
            if i
            else ["binds throughout", ""]
        )
        rows.append([name, f"{elasticity(sweep):.2f}", *free])
    rows.sort(key=lambda r: -float(r[1]))
    out["optimal-elasticity"] = _table(
        ["limit", "elasticity d ln k_x / d ln limit", "stops binding between", "bound beyond"],
        ["---", "---:", "---:", "---:"],
        rows,
    )
    rel = [
        (r["bound"] - r["closed_form"]) / r["closed_form"]
        for sweep in st["limits"].values()
        for r in sweep
    ]
    out["optimal-collocation-against-closed-form"] = _table(
        ["sweep mesh", "largest excess over the closed form", "largest shortfall"],
        ["---:", "---:", "---:"],
        [[f"{st['limits_mesh']} intervals", f"{max(max(rel), 0.0):.1e}", f"{-min(rel):.1e}"]],
    )
    parts = []
    for name, sweep in st["limits"].items():
        parts += [
            f"**{name}** (elasticity d ln k_x / d ln {name} at the default: "
            f"{elasticity(sweep):.2f})",
            "",
            _table(
                [
                    name,
                    "bound (m/s)",
                    "T (s)",
                    "binds",
                    "best stroke, closed form (m/s)",
                    "family (5) optimum (m/s)",
                ],
                ["---:", "---:", "---:", "---", "---:", "---:"],
                [
                    [
                        f"{r['value']:.4g}",
                        f"{r['bound']:.4f}",
                        f"{r['period']:.3f}",
                        ", ".join(r["binding"]),
                        f"{r['closed_form']:.4f}",
                        f"{r['family_optimum']:.4f}",
                    ]
                    for r in sweep
                ],
            ),
            "",
        ]
    out["optimal-limits"] = "\n".join(parts)
    out["optimal-front"] = _table(
        [
            "w",
            "speed (m/s)",
            "mean a^2",
            "reward rate",
            "best stroke's reward rate",
            "max phid",
            "binds",
        ],
        ["---:", "---:", "---:", "---:", "---:", "---:", "---"],
        [
            [
                f"{r['weight']:g}",
                f"{r['speed']:.4f}",
                f"{r['ctrl_cost']:.4f}",
                f"{r['reward_rate']:.4f}",
                f"{r['stroke_reward_rate']:.4f}",
                f"{r['max_phid']:.2f}",
                ", ".join(r["binding"]) or "none",
            ]
            for r in st["front"]
        ],
    )
    bound_at = {r["weight"]: r["reward_rate"] for r in st["front"]}
    out["optimal-agents"] = _table(
        [
            "agent",
            "w",
            "steady speed (m/s)",
            "speed along its path (m/s)",
            "heading turned in 100 s (rad)",
            "mean a^2",
            "reward rate",
            "bound's reward rate",
        ],
        ["---", "---:", "---:", "---:", "---:", "---:", "---:", "---:"],
        [
            [
                f"`{a['agent']}`",
                f"{a['weight']:g}",
                f"{a['steady_speed']:.3f}",
                f"{a['path_length_speed']:.3f}",
                f"{a['heading_turned']:.1f}",
                f"{a['mean_action_sq']:.3f}",
                f"{a['reward_rate']:.3f}",
                f"{bound_at.get(a['weight'], float('nan')):.4f}",
            ]
            for a in st["agents"]
        ],
    )
    return out


def write_page(path: Path, st: dict[str, Any], args: Args) -> None:
    """Fills the tables of ``path`` (docs/optimal.md), whose prose people write."""
    fill_page(path, tables(st, args))


if __name__ == "__main__":
    main()
