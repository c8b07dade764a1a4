"""The registered tasks: their ids, keywords and episode lengths.

``import roller_racer`` registers each of them with Gymnasium (``gym.make``, ``gym.make_vec``
with ``vectorization_mode="vector_entry_point"``, SB3's ``make_vec_env``, rl-zoo3).

- ``RollerRacer-v0``: the nominal vehicle (Table II), 20 s episodes from rest; no score.
- ``RollerRacer-v1``: the nominal vehicle, 300 s episodes, scored.
- ``RollerRacerRandom-v0``: every Table II parameter drawn within +-10% at each reset
  (``domain_randomization=0.1``), 300 s episodes, scored; a vehicle whose best forward
  stroke is slower than 0.1 m/s is drawn again (``min_bound``).
- ``RollerRacerPrototype-v0``: the paper's prototype as section IV describes it: the hinge's
  zero off by an offset drawn within +-0.02 rad at each reset, play at the joint, sensor
  noise and a command one control step late (``PROTOTYPE``, docs/prototype.md), on a vehicle
  drawn within +-5% of Table II; 300 s episodes, scored along the heading the episode
  started with, over the nominal vehicle's bound (``score_axis="start_heading"``,
  ``score_bound="nominal"``): a vehicle the offset turns onto a circle scores only what it
  covers along a straight line.

**The score** of a scored task's episode is its ``info["score"]`` at the episode's end: the
forward progress over the episode's last 100 s (from ``score_from`` = 200 s to 300 s) — the
displacement of the hinge P projected on the mean heading psi over that part, per second —
divided by the vehicle's bound ``info["bound"]``, the speed of its best stroke gait (the
kernel's closed form, ``analysis.optimal_stroke``). It is the measure of ``roller-racer
robustness`` (300 s from rest, the last 100 s): 1 is the best stroke in its periodic regime.
The first 200 s are the policy's to adapt to the vehicle and to reach its regime, which is
slow: from rest, the best stroke itself makes 0.91 of its speed over 50-60 s, 0.98 over
90-100 s and 0.99-1.00 from 200 s on (docs/tasks.md). ``info["score"]`` is present from
step 10001 on: the score so far.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: ``max_episode_steps`` meaning "the registered task's episode length"
REGISTERED = "registered"

#: the measurement protocol, one home for every measure of a policy's speed (the scored
#: tasks' score, `roller-racer robustness`, `compare`, the benchmarks): an episode of
#: EPISODE_SECONDS from rest, scored over its last TAIL_SECONDS, from SCORE_FROM on (s)
EPISODE_SECONDS = 300.0
TAIL_SECONDS = 100.0
SCORE_FROM = EPISODE_SECONDS - TAIL_SECONDS
#: the slowest bound (m/s) a drawn vehicle may have
MIN_BOUND = 0.1
#: the prototype's imperfections at the values the prototype task uses (docs/prototype.md
#: says where each comes from): the offset is drawn per episode, around 0
PROTOTYPE: dict[str, Any] = {
    "phi_offset_spread": 0.02,
    "backlash": 0.01,
    "obs_noise": 0.01,
    "action_delay": 1,
}
#: the env step of every task (s): the env's default
_DT = 0.02


@dataclass(frozen=True)
class Task:
    """A registered task: the env keywords it fixes and its episode length."""

    kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int = 1000

    @property
    def scored(self) -> bool:
        return self.kwargs.get("score_from") is not None


_SCORED = {"score_from": SCORE_FROM}
_STEPS = int(round(EPISODE_SECONDS / _DT))

#: every registered task, by id
TASKS: dict[str, Task] = {
    "RollerRacer-v0": Task(),
    "RollerRacer-v1": Task(dict(_SCORED), _STEPS),
    "RollerRacerRandom-v0": Task(
        {"domain_randomization": 0.1, **_SCORED, "min_bound": MIN_BOUND}, _STEPS
    ),
    "RollerRacerPrototype-v0": Task(
        {
            "domain_randomization": 0.05,
            **PROTOTYPE,
            **_SCORED,
            "score_axis": "start_heading",
            "score_bound": "nominal",
            "min_bound": MIN_BOUND,
        },
        _STEPS,
    ),
}
#: the registered ids, the nominal one first
ENV_IDS: tuple[str, ...] = tuple(TASKS)

#: the goal-reaching episode's length (s): see GOAL_TASKS
GOAL_EPISODE_SECONDS = 60.0
#: the goal-reaching tasks (``roller_racer.goal_env``: a Dict observation, a goal per
#: episode), by id. ``RollerRacerGoal-v0``: the nominal vehicle, goals 5 to 20 m away in any
#: direction, reached within 0.5 m, the dense reward; GOAL_EPISODE_SECONDS episodes.
GOAL_TASKS: dict[str, Task] = {
    "RollerRacerGoal-v0": Task({}, int(round(GOAL_EPISODE_SECONDS / _DT))),
}
#: the goal-reaching tasks' ids
GOAL_ENV_IDS: tuple[str, ...] = tuple(GOAL_TASKS)


def register_all() -> None:
    """Registers every task with Gymnasium (once)."""
    from gymnasium.envs.registration import register, registry

    for env_id, task in TASKS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="roller_racer.env:RollerRacerEnv",
                vector_entry_point="roller_racer.env:RollerRacerVectorEnv",
                max_episode_steps=task.max_episode_steps,
                kwargs=dict(task.kwargs),
            )
    for env_id, task in GOAL_TASKS.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="roller_racer.goal_env:RollerRacerGoalEnv",
                vector_entry_point="roller_racer.goal_env:RollerRacerGoalVectorEnv",
                max_episode_steps=task.max_episode_steps,
                kwargs=dict(task.kwargs),
            )
