"""A record of the nominal vehicle that only a test registers (``tasks.register``):
RollerRacer-v1's, with 20 s episodes scored from 10 s, two held-out episodes and one to
select on, and the grid and references it is given."""

from __future__ import annotations

from dataclasses import replace

from roller_racer import tasks


def small_nominal(
    task_id: str, grid: dict[str, tasks.Entry], references: dict[str, str] | None = None
) -> tasks.Task:
    rec = tasks.get("RollerRacer-v1")
    return replace(
        rec,
        id=task_id,
        kwargs={"score_from": 10.0},
        max_episode_steps=1000,
        score=replace(rec.scoring(), held_out=tasks.Seeds(0, 2), selection=tasks.Seeds(7, 1)),
        references=references or {},
        train_set=f"env_id={task_id},eval.task.episodes=1,eval.select=task.median",
        grid=grid,
    )
