"""A policy on a scored task's own episodes, scored as the task scores them.

``roller-racer robustness`` has a measure of its own (the progress along the mean heading
over the tail, over each vehicle's own bound). A task's score can be another one: on
``RollerRacerPrototype-v0`` it is the progress along the heading the episode started with,
over the nominal vehicle's bound (docs/prototype.md). ``task_scores`` drives a policy on the
registered task itself, with every keyword of the task, and reads each episode's
``info["score"]`` at its end: what a user of the task would get. Episode i is the one the
task's env gives after ``reset(seed=seed + i)``, so two policies meet the same vehicles,
offsets and noise.

Beside the score it reports how straight each episode stays: the drift of the heading over
the scored part, per minute (rad/min). Platform 1's heading swings with every stroke (by tenths
of a radian, every half second), so the heading at two instants would say more about the
stroke's phase than about the drift: the drift is the mean heading over the scored part's
last ``WINDOW`` seconds less its mean over the first ``WINDOW`` seconds, over the time
between the two windows' middles.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from roller_racer import RollerRacerGoalVectorEnv, RollerRacerVectorEnv, analysis, tasks
from roller_racer.tasks import GOAL_TASKS, TASKS

#: the first reset seed of the episodes a training run selects its model on (the prototype
#: task's record): apart from the reported episodes (reset seeds 0, 1, ...)
SELECT_SEED = tasks.get("RollerRacerPrototype-v0").scoring().selection.first
#: A goal task's reported goals start at reset seed GOAL_HELD_OUT_SEED (the reference
#: controller's 200 held-out goals, docs/tasks.md), and a training run selects its model on
#: goals from GOAL_SELECT_SEED: the goal task's record's.
_GOAL = tasks.get("RollerRacerGoal-v0").scoring()
GOAL_HELD_OUT_SEED = _GOAL.held_out.first
GOAL_SELECT_SEED = _GOAL.selection.first
#: the windows (s) the heading is averaged over at each end of the scored part
WINDOW = 10.0


def task_kwargs(task: str, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The env keywords a policy is scored with on ``task``: the policy's own (its
    observation and action settings) with every keyword of the task over them."""
    if task in GOAL_TASKS:
        return dict(env_kwargs or {}) | GOAL_TASKS[task].kwargs
    if task not in TASKS:
        raise ValueError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
    if not TASKS[task].scored:
        raise ValueError(f"{task} has no score (no score_from)")
    return dict(env_kwargs or {}) | TASKS[task].kwargs


def task_scores(
    policy: analysis.Policy,
    task: str,
    episodes: int = 64,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    window: float | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """Runs ``policy`` (batched, SB3's ``predict``, deterministic) on ``episodes`` episodes
    of the scored ``task`` at once, from reset seeds ``seed``, ``seed + 1``, ...; returns per
    episode ``score`` (its ``info["score"]`` at the end), ``drift`` (the mean heading's turn
    over the scored part, rad per minute; the module's docs) and ``bound`` (the vehicle's
    own, m/s). ``window`` (s, default ``WINDOW``, or half the scored part where that is
    shorter): the length of the two averages of the drift. ``overrides``: keywords over the
    task's (``{"domain_randomization": 0.0}``: the Table II vehicle a randomised task draws
    around)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if task in GOAL_TASKS:
        return goal_scores(policy, task, episodes, seed, env_kwargs)
    kw = task_kwargs(task, env_kwargs) | (overrides or {})
    steps = TASKS[task].max_episode_steps
    # no time limit: the episode's last step is the task's, and nothing resets after it
    env = RollerRacerVectorEnv(episodes, max_episode_steps=None, **kw)
    begin = int(round(float(kw["score_from"]) / env.dt))
    # by default WINDOW, or half the scored part where that is shorter (a short task's)
    window = min(WINDOW, (steps - begin) // 2 * env.dt) if window is None else window
    width = int(round(window / env.dt))
    if not 0 < 2 * width <= steps - begin:
        raise ValueError(
            f"window must be a whole number of steps, at most half of {task}'s scored part, "
            f"got {window!r}"
        )
    obs, info = env.reset(seed=seed)

    def psi() -> np.ndarray:
        return np.array([env.state_dict(i)["psi"] for i in range(episodes)])

    first, last = np.zeros(episodes), np.zeros(episodes)  # sums of psi over the windows
    state, start = None, np.ones(episodes, dtype=bool)
    for k in range(1, steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(episodes, dtype=bool)
        obs, _, terminated, _, info = env.step(np.asarray(action, dtype=np.float32))
        if terminated.any():
            raise RuntimeError(
                f"numerical failure in episode(s) {np.flatnonzero(terminated).tolist()}"
            )
        if begin < k <= begin + width:
            first += psi()
        elif k > steps - width:
            last += psi()
    minutes = (steps - begin - width) * env.dt / 60.0  # between the windows' middles
    return {
        "score": np.asarray(info["score"], dtype=float),
        "drift": (last - first) / width / minutes,
        "bound": np.asarray(info["bound"], dtype=float),
    }


class GoalPolicy(Protocol):
    """SB3's ``predict`` signature for the goal env's Dict observations."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def goal_scores(
    policy: GoalPolicy,
    task: str,
    episodes: int = 200,
    seed: int = GOAL_HELD_OUT_SEED,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, np.ndarray]:
    """Runs ``policy`` (deterministic) on ``episodes`` goals of the goal ``task`` at once,
    episode i from reset seed ``seed + i``, each until it reaches its goal or the task's
    time limit; returns per episode ``score`` (its ``info["time_score"]``: 0 where the goal
    was not reached), ``success``, ``distance`` (m, P to the goal at the reset),
    ``bearing`` (degrees, of the goal from the heading the episode started with) and
    ``seconds`` (to the goal; nan where it was not reached)."""
    steps = GOAL_TASKS[task].max_episode_steps
    env = RollerRacerGoalVectorEnv(
        num_envs=episodes, max_episode_steps=steps, **task_kwargs(task, env_kwargs)
    )
    obs, _ = env.reset(seed=[seed + i for i in range(episodes)])
    goal = obs["desired_goal"].copy()
    won, done = np.zeros(episodes, dtype=bool), np.zeros(episodes, dtype=bool)
    score, seconds = np.zeros(episodes), np.full(episodes, np.nan)
    state, start = None, np.ones(episodes, dtype=bool)
    for k in range(1, steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(episodes, dtype=bool)
        obs, _, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
        new = (terminated | truncated) & ~done
        if new.any():  # (time_score is in the info only at the step an episode ends)
            won[new] = info["is_success"][new]
            score[new] = info["time_score"][new]
            seconds[new & won] = k * env.dt
            done |= new
        if done.all():
            break
    env.close()
    return {
        "score": score,
        "success": won.astype(float),
        "distance": np.hypot(goal[:, 0], goal[:, 1]),
        "bearing": np.degrees(np.arctan2(goal[:, 1], goal[:, 0])),
        "seconds": seconds,
    }


def summary(res: dict[str, np.ndarray]) -> dict[str, float]:
    """The scores' statistics (``robustness.summary``) and the median of |drift| (rad/min),
    or for a goal task the share of the goals reached (``success``)."""
    from roller_racer.lab.robustness import summary as stats

    if "success" in res:
        return stats(res["score"]) | {"success": float(np.mean(res["success"]))}
    return stats(res["score"]) | {"drift_median": float(np.median(np.abs(res["drift"])))}
