"""No policy scores above 1 (issue #52, item 3): each scored task's score divides by a
bound that policies chosen to inflate it do not beat.

The attackers are open-loop (an open-loop policy is a policy, and it cannot be misled by
what it observes), driven on ``gym.make_vec(id)`` exactly as registered for the task's whole
episode, scored by the task's own ``info["score"]`` at the end:

- the drive held at its limit;
- bang-bang strokes of periods 0.3-2 s, symmetric and lopsided (a lopsided stroke drives a
  circle, and at short periods a spin: platform 1 turning round while P moves);
- sums of three harmonics of a random period with a bias (circles, spins and everything
  between), as a rate driven through a gain that saturates it or as an angle tracked
  within the joint limit, then refined around the best of each vehicle (a random search
  that maximises the score);
- each vehicle's own best waisted stroke (the bound's gait) and waisted strokes around it,
  tracked through the env;
- on the prototype, where every open-loop gait drives a circle off its hinge's offset, the
  committed closed-loop agent on its fastest episodes of version 0 and on its spins.

The test fails if any of them scores above 1 + 0.005 (the issue's margin: collocation over
every periodic gait is within 0.19% of the waisted bound, docs/tasks.md). That the attack
is strong is checked too: on the nominal and the randomised vehicles its best reaches 0.9
of the bound. ``RollerRacerRandomSteadyAxis-v0`` has ``RollerRacerRandom-v1``'s vehicles,
bound and score (it differs in what a policy observes and is rewarded by), so an open-loop
attacker scores the same on both: it is not driven twice.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import roller_racer  # noqa: F401 (registers the tasks)
from roller_racer import WaistedStrokeGait, analysis, tasks

from extras import need

MARGIN = 0.005
#: the reset seeds attacked: the randomised task's slow vehicles (where the waist matters
#: most: 20, 31 and 6 are 2.3, 1.6 and 1.2 times faster waisted than stroked) and the
#: prototype's episodes that scored the most on its version 0 (7: 1.26, 21: 1.09)
VEHICLES = {
    "RollerRacer-v1": [0],
    "RollerRacerRandom-v1": [20, 31, 6],
    "RollerRacerPrototype-v1": [7, 21, 0],
}
N_RANDOM = 8  # random harmonic gaits per vehicle, of each kind
N_REFINED = 8  # refinements per vehicle (two around each of its best four)
#: a row: (kind, T, bias, amp, c1, c2, c3, p1, p2, p3); kind 0 commands the rate
#: amp (bias + sum c_j sin(j w t + p_j)), saturated; kind 1 tracks the angle bias + amp
#: (sum c_j sin(j w t + p_j)) / sum |c_j|, within the joint limit
RATE, ANGLE = 0.0, 1.0


def harmonic(rows: np.ndarray, t: float) -> np.ndarray:
    w = 2 * np.pi * t / rows[:, 1]
    return sum(rows[:, 3 + j] * np.sin(j * w + rows[:, 6 + j]) for j in (1, 2, 3))


def actions(rows: np.ndarray, t: float, dt: float, phi: np.ndarray, lim) -> np.ndarray:
    """Each row's action at time t, with the observed angle ``phi``."""
    rate = np.clip(rows[:, 3] * (rows[:, 2] + harmonic(rows, t)), -1.0, 1.0)
    norm = np.maximum(np.abs(rows[:, 4:7]).sum(axis=1), 1e-9)
    target = np.clip(
        rows[:, 2] + rows[:, 3] * harmonic(rows, t + dt) / norm, -lim.phi_max, lim.phi_max
    )
    track = np.clip((target - phi) / dt / lim.phid_max, -1.0, 1.0)
    return np.where(rows[:, 0] == RATE, rate, track)


def random_rows(rng: np.random.Generator, n: int, kind: float) -> np.ndarray:
    p = np.empty((n, 10))
    p[:, 0] = kind
    p[:, 1] = rng.uniform(0.25, 2.0, n)
    if kind == RATE:
        p[:, 2] = rng.uniform(-0.6, 0.6, n)  # a bias: lopsided strokes, circles, spins
        p[:, 3] = rng.choice([1.0, 5.0], n)
    else:
        p[:, 2] = rng.uniform(-0.3, 0.3, n)  # an offset of the swing: circles
        p[:, 3] = rng.uniform(0.3, 0.8, n)
    p[:, 4:7] = rng.uniform(-1.0, 1.0, (n, 3))
    p[:, 7:10] = rng.uniform(0.0, 2 * np.pi, (n, 3))
    return p


def bang_bang(period: float, duty: float) -> np.ndarray:
    """The bang-bang stroke of this period, +1 for the share ``duty`` of it."""
    return np.array([RATE, period, np.cos(np.pi * (1 - duty)), 1e6, 1.0, 0, 0, 0, 0, 0])


def attack(
    env_id: str, seeds: list[int], rows: np.ndarray, strokes: np.ndarray | None
) -> np.ndarray:
    """The task's score of every candidate on every vehicle: rows[v] (harmonic rows) and,
    where given, strokes[v] (waisted strokes: amplitude, rate, waist; row 0 the vehicle's
    own best, the others relative to it) tracked through the env. Returns scores[v, k]:
    vehicle v's rows, then its strokes."""
    n_rows = rows.shape[1]
    n_strokes = 0 if strokes is None else strokes.shape[1]
    per = n_rows + n_strokes
    env = gym.make_vec(env_id, num_envs=len(seeds) * per, vectorization_mode="vector_entry_point")
    obs, info = env.reset(seed=[s for s in seeds for _ in range(per)])
    u = env.unwrapped
    lim, dt = u.limits, u.dt
    idx = np.arange(len(seeds) * per).reshape(len(seeds), per)
    harm, flat = idx[:, :n_rows].ravel(), rows.reshape(-1, rows.shape[2])
    gait, wi = None, idx[:, n_rows:].ravel()
    if n_strokes:
        own = [analysis.optimal_waisted_stroke(u.env_params(int(i[0]))) for i in idx]
        base = np.array([[o["amplitude"], o["rate"], o["waist"]] for o in own])
        g = base[:, None, :] * strokes  # (vehicle, stroke, 3): relative to each one's own
        A = np.minimum(g[..., 0], lim.phi_max).ravel()
        r = np.minimum(np.minimum(g[..., 1], lim.phid_max).ravel(), np.sqrt(2 * lim.phidd_max * A))
        w = np.minimum(g[..., 2].ravel(), WaistedStrokeGait.widest(A, r, lim.phidd_max))
        gait = WaistedStrokeGait(A, r, w, lim.phidd_max, dt=dt, limits=lim)
    steps = tasks.get(env_id).max_episode_steps
    action = np.zeros((len(seeds) * per, 1), dtype=np.float32)
    state = None
    for k in range(steps):
        action[harm, 0] = actions(flat, k * dt, dt, obs[harm, 0], lim)
        if gait is not None:
            a, state = gait.predict(obs[wi], state=state)
            action[wi] = a
        obs, _, terminated, truncated, info = env.step(action)
        assert not terminated.any()
    assert truncated.all()  # the episode's end: info["score"] is the episode's score
    env.close()
    return np.asarray(info["score"], dtype=float).reshape(len(seeds), per)


@pytest.mark.parametrize("env_id", list(VEHICLES))
def test_no_policy_tried_scores_above_one(env_id):
    """Over both rounds no attacker scores above 1 + MARGIN, and on the nominal and the
    randomised vehicles the best reaches 0.9 (the bound's own gait, tracked)."""
    seeds = VEHICLES[env_id]
    rng = np.random.default_rng(52)
    fixed = [bang_bang(T, d) for T in (0.3, 0.49, 0.7, 1.0, 1.4, 2.0) for d in (0.5, 0.7)]
    fixed.append(np.array([RATE, 1.0, 1.0, 1e6, 0, 0, 0, 0, 0, 0]))  # held at +1
    first = np.stack(
        [
            np.concatenate(
                [
                    np.stack(fixed),
                    random_rows(rng, N_RANDOM, RATE),
                    random_rows(rng, N_RANDOM, ANGLE),
                ]
            )
            for _ in seeds
        ]
    )
    # the vehicle's own best waisted stroke and strokes around it (amplitude, rate, waist)
    near = np.concatenate([np.ones((1, 3)), rng.uniform([0.85, 0.8, 0.6], [1.0, 1.2, 1.4], (3, 3))])
    strokes = np.broadcast_to(near, (len(seeds), *near.shape))
    s1 = attack(env_id, seeds, first, strokes)
    # refine around each vehicle's best four harmonic rows (a random search on the score)
    best = np.argsort(-s1[:, : first.shape[1]], axis=1)[:, :4]
    refined = np.empty((len(seeds), N_REFINED, 10))
    for v in range(len(seeds)):
        parents = first[v, np.repeat(best[v], N_REFINED // 4)]
        noise = rng.normal(0.0, 0.1, parents.shape)
        noise[:, 0] = noise[:, 3] = 0.0  # the kind and the gain
        noise[:, 1] *= parents[:, 1] * 0.5  # the period by about 5%
        refined[v] = parents + noise
        refined[v, :, 1] = np.clip(refined[v, :, 1], 0.2, 2.5)
    s2 = attack(env_id, seeds, refined, None)
    scores = np.concatenate([s1, s2], axis=1)
    assert np.isfinite(scores).all()
    worst = np.unravel_index(scores.argmax(), scores.shape)
    assert scores.max() <= 1.0 + MARGIN, (env_id, scores.max(), worst)
    if env_id != "RollerRacerPrototype-v1":
        # the attack is strong enough to mean something: the bound's own gait comes near it
        assert (scores.max(axis=1) >= 0.9).all(), scores.max(axis=1)


#: the prototype's committed agent's episodes that scored the most on version 0 (7: 1.26,
#: 21: 1.09) and its spins there (20 and 26: the heading turning 60 and 52 rad a minute)
SPINS = [7, 21, 20, 26]


def test_the_prototypes_agent_and_its_spins_do_not_score_above_one():
    """Closed loop, where open loop drives circles: the committed agent of
    ``RollerRacerPrototype-v1`` (PPO along the start heading) on the episodes where it scored
    the most on version 0 and where it spins, scored as registered: none above 1 + MARGIN,
    and its best above 0.9 (it drives near the bound)."""
    need("stable_baselines3")
    from roller_racer.lab import agents

    folder = Path(__file__).resolve().parents[1] / "training/agents/ppo/RollerRacerPrototype-v1_1"
    policy = agents.load(folder).policy
    env = gym.make_vec(
        "RollerRacerPrototype-v1", num_envs=len(SPINS), vectorization_mode="vector_entry_point"
    )
    obs, _ = env.reset(seed=SPINS)
    state, start = None, np.ones(len(SPINS), dtype=bool)
    for _ in range(tasks.get("RollerRacerPrototype-v1").max_episode_steps):
        a, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start[:] = False
        obs, _, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
        assert not terminated.any()
    assert truncated.all()
    scores = np.asarray(info["score"], dtype=float)
    assert scores.max() <= 1.0 + MARGIN, scores
    assert scores.max() >= 0.9, scores
