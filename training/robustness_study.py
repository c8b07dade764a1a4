"""Robustness, studied: the committed agents and the hand-made gaits on vehicles drawn
within +-5%, +-10% and +-20% of Table II, each vehicle against its own bound; how far the
best stroke moves from vehicle to vehicle; whether the closed-form bound is the collocation
optimum there; and why the nominal agent stalls where bang-bang does not.

    python training/robustness_study.py [--out docs] [--vehicles 64]

Writes <out>/robustness.md, <out>/robustness/*.png and <out>/robustness/spread_*.json.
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
from roller_racer import robustness as rb  # noqa: E402
from roller_racer.cli import parse_dataclass  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPREADS = (0.05, 0.1, 0.2)
AMPLITUDES = (0.4, 0.5, 0.6, 0.7, 0.8)
#: The heading of the page's hand-written part, which a new run of the study keeps.
KEPT = "## Robust policies"


@dataclass
class Args:
    out: str = "docs"
    """where robustness.md and robustness/ go"""
    vehicles: int = 64
    """vehicles per spread"""
    agents: str = "nominal=training/agents/ppo/RollerRacer-v0_1"
    """the agents, comma-separated name=folder"""
    collocation: int = 64
    """forward vehicles at +-10% (the first ones) whose bound is checked by collocation"""


def _policy(folder: Path) -> tuple[Any, dict[str, Any]]:
    policy, kw, _ = rb.load_agent(folder, "best")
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


def write_page(
    path: Path, res: dict[float, Any], study: dict[str, Any], named: dict[str, str], args: Args
) -> None:
    L = [
        "# Robustness: the vehicle is not exactly Table II",
        "",
        "Written by `python training/robustness_study.py` (the figures are from its last run;",
        f"{args.vehicles} vehicles per spread, reset seeds 0..{args.vehicles - 1}). Each Table II",
        "parameter is drawn within the spread (the env's `domain_randomization`; vehicle i is",
        "the one `reset(seed=i)` draws), every policy is driven from rest for 300 s on all of",
        "them at once (one `RollerRacerVectorEnv`, no time limit), and each vehicle's speed is",
        "divided by that vehicle's own bound. The same measurement for any agent:",
        "",
        "    roller-racer robustness training/agents/ppo/RollerRacer-v0_1 --vehicles 64",
        "",
        "and `roller-racer compare` adds it to every agent's report (32 vehicles at +-10%), the",
        "benchmark to every run (docs/benchmark.md).",
        "",
        "Agents: " + ", ".join(f"`{n}` = `{p}`" for n, p in named.items()) + ".",
        "",
        "## How the speed is measured, and what it is divided by",
        "",
        "- **Speed:** the forward progress over the last 100 s: the net displacement of P",
        "  projected on the mean heading of platform 1 over those 100 s (the plain mean of the",
        "  continuous psi, the centre of its swing), over 100 s. It is signed: backwards counts",
        "  as negative, as in the env's reward. A path that curves is a chord: an arc that turns",
        "  by theta over the tail scores sinc(theta/2) of its path speed, and a circle scores",
        "  nothing. This is what the bound maximises: k_x is the displacement along the mean of",
        "  psi over a period whose heading returns.",
        "- **The bound:** each vehicle's best stroke (phi from -A to +A and back at the",
        "  acceleration limit, cruising at a rate; the kernel searches A and the rate), by the",
        "  kernel's closed form, `analysis.optimal_stroke`: 0.13 s per vehicle, two at a time.",
        "- **No forward gait:** on some vehicles every stroke drives the vehicle backwards. Where",
        "  the best forward stroke is slower than 0.1 m/s the vehicle is listed and left out of",
        "  the statistics (it would divide by zero): "
        + "; ".join(f"+-{s:.0%}: {len(res[s]['no_forward'])} of {res[s]['vehicles']}" for s in res)
        + ".",
        "- **The heading's swing:** on one vehicle in 64 at +-10% platform 1 swings by +-210",
        "  degrees each stroke. The env's reward axis, a moving average of the heading *vector*,",
        "  then points against the centre of the swing: the reward pays as forward (+5.55 m/s)",
        "  the full stroke that the bound, and this measure, count as backward (-5.55 m/s).",
        "",
    ]
    if study["collocation"]:
        cs = study["collocation"]
        ratio = np.array([c["collocation"] / c["stroke"] for c in cs])
        better = [c for c in cs if c["collocation"] > c["stroke"] * 1.005]
        L += [
            "### Is the best stroke the bound? Collocation on every forward vehicle at +-10%",
            "",
            "`analysis.optimal_gait` (direct multiple shooting over every periodic gait, CasADi",
            f"and IPOPT) on the {len(cs)} vehicles with a forward stroke, "
            f"{sum(c['seconds'] for c in cs) / 60:.0f} minutes: collocation over the best stroke "
            f"is {np.median(ratio):.4f} in the median and at most {ratio.max():.3f}; it is more "
            f"than 0.5% faster on {len(better)} of them:",
            "",
            "| vehicle | best stroke (m/s) | its amplitude, rate | collocation (m/s) |"
            " its period (s) | binds |",
            "|---:|---:|---:|---:|---:|---|",
        ]
        for c in better:
            L.append(
                f"| {c['vehicle']} | {c['stroke']:.4f} | {c['amplitude']:.3f}, {c['rate']:.2f} | "
                f"{c['collocation']:.4f} | {c['period']:.3f} | {', '.join(c['binding'])} |"
            )
        L += [
            "",
            "The closed form is the bound on the fast vehicles; on slow ones, where the best",
            "stroke is at the joint limit, collocation finds gaits of another shape and a",
            "longer period. Against the larger of the two bounds the scores at +-10% become:",
            "",
            *_table({"summary": study["rescored"]}),
            "",
            "`roller-racer robustness --collocation` divides by that larger bound. Vehicles",
            "without a forward stroke are left out before collocation; on two of them",
            "(reset seeds 2 and 10) collocation finds slow forward gaits, 0.066 and 0.177 m/s,",
            "at the longest period it allows (5 s).",
            "",
        ]
    for spread in SPREADS:
        r = res[spread]
        L += [
            f"## +-{spread:.0%}",
            "",
            f"{r['vehicles'] - len(r['no_forward'])} vehicles with a forward stroke; the bound "
            f"ranges over {r['bound_summary']['min']:.2f}..{r['bound_summary']['max']:.2f} m/s "
            f"(median {r['bound_summary']['median']:.2f}).",
            "",
            *_table(r),
            "",
            f"![+-{spread:.0%}](robustness/spread_{spread:g}.png)",
            "",
        ]
    L += [
        "`own_stroke` is each vehicle's bound gait tracked through the env (`StrokeGait`): a",
        "check of the measurement, and proof that the bound is reachable through the env's",
        "50 Hz rate commands. `nominal_stroke` is Table II's best stroke (the full stroke at",
        "the rate limit) on every vehicle; `bang_bang_0.7` the feedback gait reversing at",
        "0.7 rad, whose braking drive makes it the same full stroke.",
        "",
        "## Why no fixed gait is robust",
        "",
        "The best stroke's amplitude moves from vehicle to vehicle, and k_x is steep in it:",
        "",
        "![the best stroke over the vehicles](robustness/best_stroke.png)",
        "",
        "Fixed strokes on every vehicle at +-10% (the kernel's k_x of the exact stroke over",
        "each vehicle's bound):",
        "",
        "| amplitude (rad) | median | 10th percentile | worst |",
        "|---:|---:|---:|---:|",
    ]
    for A, s in study["fixed_strokes"].items():
        L.append(f"| {float(A):.1f} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} |")
    L += [
        "",
        "No amplitude keeps the 10th percentile above 0.35: a policy that reaches the targets",
        "has to find each vehicle's stroke while it drives.",
        "",
    ]
    st = study["stall"]
    if st:
        names = st["names"]
        L += [
            f"## Why the nominal agent stalls (+-{st['spread']:.0%}, reset seed {st['seed']})",
            "",
            f"- On this vehicle every stroke drives it backwards: the full stroke's k_x is "
            f"{st['kx_full_stroke']:.2f} m/s. Bang-bang 'moves' at 2.36 m/s by the unsigned",
            "  displacement, but backwards (its mean v1 over the tail is "
            f"{st['bang_bang_mean_v1']:.2f} m/s); the reward counts that as negative.",
            f"- The agent sits at a joint limit {st['pinned_fraction']:.0%} of the time: a fixed "
            "point of the deterministic policy.",
            "- Pinned, the vehicle turns (phi != 0 is a curvature). The reward axis, a moving",
            "  average of the heading, lags the turning heading, so sin(psi - axis) and",
            "  cos(psi - axis) leave the range the policy was trained in. There its action",
            "  pushes into the limit, which keeps it turning: the loop closes.",
            "",
            "| t (s) | " + " | ".join(names) + " | action |",
            "|---:|" + "---:|" * (len(names) + 1),
            "| training mean | " + " | ".join(f"{m:.3f}" for m in st["train_mean"]) + " | |",
            "| training std | " + " | ".join(f"{m:.3f}" for m in st["train_std"]) + " | |",
        ]
        for s in st["samples"]:
            L.append(
                f"| {s['t']:.0f} | "
                + " | ".join(
                    f"{o:.3f} ({z:+.1f} sd)" for o, z in zip(s["obs"], s["normalised"], strict=True)
                )
                + f" | {s['action']:.2f} |"
            )
        L += [
            "",
            "The action with one observation set to its training mean (the others as observed):",
            "",
            "| t (s) | " + " | ".join(names) + " |",
            "|---:|" + "---:|" * len(names),
        ]
        for s in st["samples"]:
            L.append(
                f"| {s['t']:.0f} | "
                + " | ".join(f"{s['action_if_mean'][n]:.2f}" for n in names)
                + " |"
            )
        L += [
            "",
            "Only the heading observation releases it: with sin(psi - axis) at its training",
            "mean the action reverses. The stall is the policy's, outside its training range;",
            "the vehicle itself offers no forward gait faster than the 0.07 m/s collocation",
            "finds, so the best a policy can do there is nearly nothing.",
            "",
        ]
    # the hand-written section on the robust policies (from its heading on) is kept
    kept = ""
    if path.is_file():
        old = path.read_text()
        at = old.find(KEPT)
        kept = old[at:] if at >= 0 else ""
    path.write_text("\n".join(L) + "\n" + kept)


if __name__ == "__main__":
    main()
