"""Robustness, studied: the committed agents and the hand-made gaits on vehicles drawn
within +-5%, +-10% and +-20% of Table II, each vehicle against its own bound; how far the
best stroke moves from vehicle to vehicle; whether the closed-form bound is the collocation
optimum there; and why the nominal agent stalls where bang-bang does not.

    python training/robustness_study.py [--out docs] [--vehicles 64]

Writes <out>/robustness/*.png, <out>/robustness/spread_*.json and study.json, and fills the
tables of <out>/robustness.md (its marked sections; the prose around them is written by
people). ``--page-only`` rewrites the tables from those files.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roller_racer import BangBangFeedback, RollerRacerEnv, analysis  # noqa: E402
from roller_racer.lab import agents  # noqa: E402
from roller_racer.lab import robustness as rb  # noqa: E402
from roller_racer.lab.cli import parse_dataclass  # noqa: E402
from roller_racer.sections import fill_page  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPREADS = (0.05, 0.1, 0.2)
AMPLITUDES = (0.4, 0.5, 0.6, 0.7, 0.8)


#: The heading of the page's hand-written part, which a new run of the study keeps.
@dataclass
class Args:
    out: str = "docs"
    """where robustness.md and robustness/ go"""
    vehicles: int = 64
    """vehicles per spread"""
    agents: str = (
        "nominal=training/agents/ppo/RollerRacer-v0_1,"
        "robust10=training/agents/robust10/ppo/RollerRacerRandomSteadyAxis-v0_1"
    )
    """the agents, comma-separated name=folder"""
    collocation: int = 64
    """forward vehicles at +-10% (the first ones) whose bound is checked by collocation"""
    page_only: bool = False
    """only rewrite robustness.md's tables from robustness/*.json"""


def _policy(folder: Path) -> tuple[Any, dict[str, Any]]:
    policy, kw = agents.load(folder, "best")[:2]
    return policy, kw


def stroke_kx(A: float, params: dict[str, float]) -> float:
    """k_x of the stroke of amplitude A at the default rate and acceleration limits."""
    return analysis.stroke_speed(A, 10.0, params)


def stall(folder: Path, seed: int = 2, spread: float = 0.1) -> dict[str, Any]:
    """The nominal agent on the vehicle the reset with ``seed`` draws: where it sits, what
    it observes there (normalised as the policy sees it), and what it would do if one
    observation were set to its training mean."""
    policy, kw = _policy(folder)
    vn = policy.vecnormalize
    env = RollerRacerEnv(**kw, domain_randomization=spread)
    obs, _ = env.reset(seed=seed)
    names = ["phi", "phid", "v1", "omega", "sin(psi - axis)", "cos(psi - axis)"]
    pinned, samples = 0, []
    steps = 15000
    for k in range(steps):
        a, _ = policy.predict(obs, deterministic=True)
        obs, *_ = env.step(a)
        if abs(obs[0]) > 0.79 and abs(obs[1]) < 1e-3:
            pinned += 1
        if k in (2500, 10000, 14999):
            o = obs.copy()
            row = {"t": (k + 1) * env.dt, "obs": o.tolist()}
            row["normalised"] = vn.normalize_obs(o).tolist()
            row["action"] = float(np.ravel(a)[0])
            row["action_if_mean"] = {}
            for j, n in enumerate(names):
                o2 = o.copy()
                o2[j] = vn.obs_rms.mean[j]
                row["action_if_mean"][n] = float(np.ravel(policy.predict(o2)[0])[0])
            samples.append(row)
    bb = analysis.rollout(
        BangBangFeedback(0.7), 300.0, {**kw, "domain_randomization": spread}, seed
    )
    return {
        "seed": seed,
        "spread": spread,
        "pinned_fraction": pinned / steps,
        "names": names,
        "train_mean": vn.obs_rms.mean.tolist(),
        "train_std": np.sqrt(vn.obs_rms.var).tolist(),
        "samples": samples,
        "kx_full_stroke": stroke_kx(0.8, rb.draw(spread, seed + 1)[seed]),
        "bang_bang_mean_v1": float(bb["v1"][-5000:].mean()),
    }


def main(argv: list[str] | None = None) -> None:
    args = parse_dataclass(Args, argv, __doc__, command="robustness_study")
    if args.page_only:
        page_only(args)
        return
    out = Path(args.out)
    figs = out / "robustness"
    figs.mkdir(parents=True, exist_ok=True)
    named = dict(item.split("=", 1) for item in args.agents.split(",") if item.strip())
    policies, kws = {}, {}
    for name, folder in named.items():
        policies[name], kws[name] = _policy(ROOT / folder)
    # every agent is measured in its own env (its heading_tau, say): one evaluation each,
    # the gaits with the first
    t0 = time.perf_counter()
    res: dict[float, dict[str, Any]] = {}
    for spread in SPREADS:
        merged: dict[str, Any] | None = None
        for i, (name, policy) in enumerate(policies.items()):
            r = rb.evaluate(
                {name: policy}, spread, args.vehicles, env_kwargs=kws[name], gaits=i == 0
            )
            if merged is None:
                merged = r
            else:
                merged["policies"].insert(len(merged["policies"]) - len(rb.GAITS), name)
                merged["summary"][name] = r["summary"][name]
                for row, other in zip(merged["table"], r["table"], strict=True):
                    row[name] = other[name]
        assert merged is not None
        order = [n for n in merged["policies"] if n not in rb.GAITS] + list(rb.GAITS)
        merged["policies"] = order
        merged["summary"] = {n: merged["summary"][n] for n in order}
        res[spread] = merged
        (figs / f"spread_{spread:g}.json").write_text(json.dumps(merged, indent=1))
        rb.plot(figs / f"spread_{spread:g}.png", merged)
        print(rb.format_summary(merged), flush=True)

    # how the best stroke moves: its amplitude and speed over the vehicles, per spread
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for spread in SPREADS:
        rows = res[spread]["table"]
        ax1.hist(
            [r["bound_amplitude"] for r in rows if r["forward"]],
            bins=20,
            alpha=0.5,
            label=f"+-{spread:.0%}",
        )
        ax2.hist([r["bound"] for r in rows], bins=20, alpha=0.5, label=f"+-{spread:.0%}")
    ax1.set(xlabel="amplitude of the best forward stroke (rad)", ylabel="vehicles")
    ax2.set(xlabel="the bound: k_x of the best forward stroke (m/s)", ylabel="vehicles")
    ax1.legend()
    fig.tight_layout()
    fig.savefig(figs / "best_stroke.png", dpi=110)
    plt.close(fig)

    # fixed strokes on every vehicle at +-10%: the kernel's k_x over each vehicle's bound
    ten = res[0.1]
    fwd = [r for r in ten["table"] if r["forward"]]
    fixed = {}
    for A in AMPLITUDES:
        s = np.array([stroke_kx(A, r["params"]) / r["bound"] for r in fwd])
        fixed[A] = rb.summary(s)

    colloc = []
    for r in fwd[: args.collocation]:
        t1 = time.perf_counter()
        g = analysis.optimal_gait(r["params"])
        colloc.append(
            {
                "vehicle": r["vehicle"],
                "stroke": r["bound"],
                "amplitude": r["bound_amplitude"],
                "rate": r["bound_rate"],
                "collocation": g.speed,
                "period": g.period,
                "max_phi": float(np.abs(g.phi).max()),
                "binding": list(g.binding),
                "seconds": time.perf_counter() - t1,
            }
        )
        print(f"collocation, vehicle {r['vehicle']}: {g.summary()}", flush=True)

    # the scores at +-10% against the larger of the two bounds, on the vehicles checked
    checked = {c["vehicle"]: max(c["stroke"], c["collocation"]) for c in colloc}
    rescored = {
        n: rb.summary(
            np.array(
                [r[n]["speed"] / checked[r["vehicle"]] for r in fwd if r["vehicle"] in checked]
            )
        )
        for n in ten["policies"]
    }
    st = stall(ROOT / named["nominal"]) if "nominal" in named else None
    study = {
        "fixed_strokes": {str(k): v for k, v in fixed.items()},
        "collocation": colloc,
        "rescored": rescored,
        "stall": st,
        "seconds": time.perf_counter() - t0,
    }
    (figs / "study.json").write_text(json.dumps(study, indent=1))
    write_page(out / "robustness.md", res, study, named, args)
    print(f"wrote {out / 'robustness.md'} in {study['seconds']:.0f} s")


def _table(res: dict[str, Any]) -> list[str]:
    lines = [
        "| policy | median | 10th percentile | worst | CVaR 10% | mean |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for n, s in res["summary"].items():
        lines.append(
            f"| {n} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{s['cvar10']:.3f} | {s['mean']:.3f} |"
        )
    return lines


def tables(
    res: dict[float, Any], study: dict[str, Any], named: dict[str, str], args: Args
) -> dict[str, str]:
    """The page's tables, by the name of their marked section in docs/robustness.md (the
    prose around them is written by people)."""
    out: dict[str, list[str]] = {}
    out["robustness-agents"] = [
        "| agent | folder |",
        "|---|---|",
        *(f"| `{n}` | `{p}` |" for n, p in named.items()),
    ]
    out["robustness-no-forward"] = [
        "| spread | vehicles | without a forward stroke (reset seeds) |",
        "|---:|---:|---|",
        *(
            f"| +-{s:.0%} | {res[s]['vehicles']} | {len(res[s]['no_forward'])} "
            f"({', '.join(str(v) for v in res[s]['no_forward']) or 'none'}) |"
            for s in res
        ),
    ]
    if study["collocation"]:
        cs = study["collocation"]
        ratio = np.array([c["collocation"] / c["stroke"] for c in cs])
        better = [c for c in cs if c["collocation"] > c["stroke"] * 1.005]
        out["robustness-collocation"] = [
            "| vehicles solved | minutes | collocation / best stroke, median | largest |"
            " more than 0.5% faster on |",
            "|---:|---:|---:|---:|---:|",
            f"| {len(cs)} | {sum(c['seconds'] for c in cs) / 60:.0f} | {np.median(ratio):.4f} | "
            f"{ratio.max():.3f} | {len(better)} |",
            "",
            "| vehicle | best stroke (m/s) | its amplitude, rate | collocation (m/s) |"
            " its period (s) | binds |",
            "|---:|---:|---:|---:|---:|---|",
            *(
                f"| {c['vehicle']} | {c['stroke']:.4f} | {c['amplitude']:.3f}, {c['rate']:.2f} | "
                f"{c['collocation']:.4f} | {c['period']:.3f} | {', '.join(c['binding'])} |"
                for c in better
            ),
        ]
        out["robustness-collocation-rescored"] = _table({"summary": study["rescored"]})
    for spread in SPREADS:
        r = res[spread]
        b = r["bound_summary"]
        out[f"robustness-spread-{spread:g}"] = [
            "| vehicles with a forward stroke | bound, min (m/s) | median | max |",
            "|---:|---:|---:|---:|",
            f"| {r['vehicles'] - len(r['no_forward'])} of {r['vehicles']} | {b['min']:.2f} | "
            f"{b['median']:.2f} | {b['max']:.2f} |",
            "",
            *_table(r),
            "",
            f"![+-{spread:.0%}](robustness/spread_{spread:g}.png)",
        ]
    out["robustness-fixed-strokes"] = [
        "| amplitude (rad) | median | 10th percentile | worst |",
        "|---:|---:|---:|---:|",
        *(
            f"| {float(A):.1f} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} |"
            for A, s in study["fixed_strokes"].items()
        ),
    ]
    st = study["stall"]
    if st:
        names = st["names"]
        out["robustness-stall"] = [
            "| vehicle (+-10%, reset seed) | full stroke's k_x (m/s) | bang-bang's mean v1 over"
            " the tail (m/s) | time at a joint limit |",
            "|---:|---:|---:|---:|",
            f"| {st['seed']} | {st['kx_full_stroke']:.2f} | {st['bang_bang_mean_v1']:.2f} | "
            f"{st['pinned_fraction']:.0%} |",
            "",
            "| t (s) | " + " | ".join(names) + " | action |",
            "|---:|" + "---:|" * (len(names) + 1),
            "| training mean | " + " | ".join(f"{m:.3f}" for m in st["train_mean"]) + " | |",
            "| training std | " + " | ".join(f"{m:.3f}" for m in st["train_std"]) + " | |",
            *(
                f"| {s['t']:.0f} | "
                + " | ".join(
                    f"{o:.3f} ({z:+.1f} sd)" for o, z in zip(s["obs"], s["normalised"], strict=True)
                )
                + f" | {s['action']:.2f} |"
                for s in st["samples"]
            ),
        ]
        out["robustness-stall-released"] = [
            "| t (s) | " + " | ".join(names) + " |",
            "|---:|" + "---:|" * len(names),
            *(
                f"| {s['t']:.0f} | "
                + " | ".join(f"{s['action_if_mean'][n]:.2f}" for n in names)
                + " |"
                for s in st["samples"]
            ),
        ]
    return {name: "\n".join(lines) for name, lines in out.items()}


def write_page(
    path: Path, res: dict[float, Any], study: dict[str, Any], named: dict[str, str], args: Args
) -> None:
    """Fills the tables of ``path`` (docs/robustness.md), whose prose people write."""
    fill_page(path, tables(res, study, named, args))


def page_only(args: Args) -> None:
    """Rewrites the page's tables from the last run's result files."""
    out = Path(args.out)
    figs = out / "robustness"
    res = {s: json.loads((figs / f"spread_{s:g}.json").read_text()) for s in SPREADS}
    study = json.loads((figs / "study.json").read_text())
    named = dict(item.split("=", 1) for item in args.agents.split(",") if item.strip())
    write_page(out / "robustness.md", res, study, named, args)


if __name__ == "__main__":
    main()
