"""The task registry: one record (``Task``) per registered id, the one table that
Gymnasium's registration, the docs' task table (``table``) and the lab's benchmarks read:
the id, the env's entry points and the keywords it fixes, the episode length, the score (its
``info`` key, statistics, targets, held-out and selection reset seeds), what
``info["bound"]`` is, the reference policies and what a training config changes to train on
it. ``tasks.get(id)`` is a task's record, ``tasks.all()`` all of them (the names of MuJoCo
Playground's ``registry`` and EnvPool's table).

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

Version 1 of the randomised and the prototype tasks divides by a bound no gait tried beats
(``bound_gait="waisted"``: each vehicle's best *waisted* stroke, within 0.19% of collocation
over every periodic gait where collocation was run; docs/tasks.md); version 0 keeps the
best stroke, which gaits of another shape beat on slow vehicles (up to 2.3 times), and
Gymnasium warns that a newer version exists.

- ``RollerRacerRandom-v1``: ``RollerRacerRandom-v0`` over each vehicle's best waisted stroke.
- ``RollerRacerRandomSteadyAxis-v0``: ``RollerRacerRandom-v1`` with the reward's axis (and
  observations 4-5) on a 20 s average of the heading (``heading_tau=20``), as the per-step
  learners' committed agents were trained.
- ``RollerRacerPrototype-v1``: ``RollerRacerPrototype-v0`` rewarded along the start heading
  (``reward_axis="start_heading"``, as its committed agent was trained) and scored over the
  drawn vehicle's own best waisted stroke (``score_bound="vehicle"``): version 0 divides by
  Table II's, which faster drawn vehicles beat (up to 1.26).
- ``RollerRacerGoal-v0``: goals 5 to 20 m away in any direction, reached within 0.5 m.
- ``RollerRacerGoal-v1``: ``RollerRacerGoal-v0`` with the phase clock (observations of the
  nominal best stroke's period, ``phase_clock=0.4867``), as its committed agents were trained.

A committed agent lives under the id it runs on as registered (rl-zoo3's layout,
``<algo>/<id>_<n>``); ``check_agent(id, keywords)`` refuses a policy whose keywords the id
lacks, naming the id it runs on.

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

from collections.abc import Iterator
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
#: the reference policies that are gaits, not committed agents: each vehicle's best stroke,
#: Table II's best stroke (open loop), the goal task's reference controller
REFERENCE_GAITS = ("own_stroke", "nominal_stroke", "goal_stroke")
#: the SB3 algorithms whose committed agents of RollerRacer-v0 are references elsewhere
ALGOS = ("ppo", "a2c", "sac", "td3", "tqc", "crossq")


@dataclass(frozen=True)
class Seeds:
    """A run of reset seeds: ``count`` instances (vehicles, episodes or goals) from
    ``first``, each the instance ``env.reset(seed=first + k)`` draws."""

    first: int
    count: int

    def __iter__(self) -> Iterator[int]:
        return iter(range(self.first, self.first + self.count))


@dataclass(frozen=True)
class Score:
    """How a task scores a policy: ``info[key]`` at each episode's end, over the held-out
    instances ``held_out`` (every one of them scored: a redrawn vehicle is scored as it was
    redrawn), summarised by ``statistics``, against ``targets`` (statistic -> the value a
    policy is asked to reach) and, where ``beat`` names one of the task's reference rows,
    with a median above that row's; training runs select their model on ``selection``,
    apart from the held-out ones."""

    held_out: Seeds
    selection: Seeds
    key: str = "score"
    statistics: tuple[str, ...] = ("median", "p10", "worst", "cvar10", "mean")
    targets: dict[str, float] = field(default_factory=dict)
    beat: str | None = None


@dataclass(frozen=True)
class Entry:
    """One entry of a task's benchmark grid, trained on ``seeds`` seeds (0, 1, ...). An
    ``sb3`` entry is a training config of the package (``roller_racer/configs/<config>``)
    evaluated every ``every`` env steps on the selection instances, with ``overrides``
    (train's ``--set``) after the task's ``train_set``. A ``teacher`` entry is ``roller-racer
    teacher`` with ``overrides`` as its flags (it keeps its last model: no selection)."""

    config: str
    seeds: int
    every: int
    overrides: str = ""
    kind: str = "sb3"


@dataclass(frozen=True)
class Task:
    """One registered task: what ``gym.register`` is given (``id``, the entry points, the
    env keywords ``kwargs`` it fixes and ``max_episode_steps``), what its table in the docs
    says (``vehicle``, ``summary``: what its ``info["score"]`` measures), how it scores a
    policy (``score``, None for the unscored tasks) against what (``bound``: what
    ``info["bound"]`` is at reset), its reference policies (``references``: row name ->
    an agent of the zoo's layout, ``<algo>/<env id>_<n>``, or a named gait), and what every
    training config changes to train on it (``train_set``, as ``roller-racer train
    --set``), and its benchmark grid (``grid``: entry name -> ``Entry``; ``roller-racer
    benchmark --task ID`` runs a task whose record has one)."""

    id: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int = 1000
    entry_point: str = "roller_racer.env:RollerRacerEnv"
    vector_entry_point: str = "roller_racer.env:RollerRacerVectorEnv"
    vehicle: str = "Table II"
    summary: str = "none"
    score: Score | None = None
    bound: str | None = None
    references: dict[str, str] = field(default_factory=dict)
    train_set: str = ""
    grid: dict[str, Entry] = field(default_factory=dict)

    def scoring(self) -> Score:
        """How the task scores a policy (``score``); a ValueError for a task that has no
        score."""
        if self.score is None:
            raise ValueError(f"{self.id} has no score: it is not a scored task")
        return self.score

    @property
    def scored(self) -> bool:
        """Whether the drive env scores its episodes (``score_from``)."""
        return self.kwargs.get("score_from") is not None

    @property
    def name(self) -> str:
        """The id without its version: ``RollerRacerRandom`` of ``RollerRacerRandom-v0``."""
        return self.id.rpartition("-v")[0]

    @property
    def version(self) -> int:
        """The id's version: 0 of ``RollerRacerRandom-v0``."""
        return int(self.id.rpartition("-v")[2])

    @property
    def goal(self) -> bool:
        """Whether it is a goal-reaching task (``roller_racer.goal_env``)."""
        return self.entry_point.startswith("roller_racer.goal_env:")

    @property
    def seconds(self) -> float:
        """The episode's length in seconds."""
        return self.max_episode_steps * _DT


_SCORED = {"score_from": SCORE_FROM}
_STEPS = int(round(EPISODE_SECONDS / _DT))
#: the goal-reaching episode's length (s): see RollerRacerGoal-v0
GOAL_EPISODE_SECONDS = 60.0
#: the goal task's phase clock (s): the nominal best stroke's period (RollerRacerGoal-v1)
GOAL_PHASE_CLOCK = 0.4867
#: the randomised task's keywords and score (RollerRacerRandom-v0, -v1 and the steady axis)
_RANDOM: dict[str, Any] = {"domain_randomization": 0.1, **_SCORED, "min_bound": MIN_BOUND}
_RANDOM_SCORE = Score(
    held_out=Seeds(0, 64),
    selection=Seeds(100_000, 32),
    targets={"median": 0.98, "p10": 0.95, "table_ii": 0.99},
)
#: the heading's time constant (s) of RollerRacerRandomSteadyAxis-v0: the per-step learners'
STEADY_HEADING_TAU = 20.0
#: the algorithms whose committed agents are RollerRacerRandomSteadyAxis-v0's
STEADY_AXIS_ALGOS = ("ppo", "a2c", "sac", "td3", "ppo_lstm")
_GOAL_SCORE = Score(
    held_out=Seeds(100_000, 200),
    selection=Seeds(200_000, 50),
    key="time_score",
    statistics=("success", "median", "p10", "mean"),
    targets={"success": 0.95},
    beat="reference controller (GoalStroke)",
)

#: the nominal task's benchmark grid (RollerRacer-v1): each algorithm's config of the
#: package as it is, on SB3 and on SBX (``backend=sbx``: run where the sbx extra is installed)
_NOMINAL_GRID = {
    **{a: Entry(f"{a}.yaml", 10 if a == "ppo" else 5, 25_000) for a in ("ppo", "a2c")},
    **{a: Entry(f"{a}.yaml", 5, 10_000) for a in ("sac", "td3", "tqc", "crossq")},
    **{
        f"{a}-sbx": Entry(f"{a}.yaml", 5, 25_000 if a == "ppo" else 10_000, "backend=sbx")
        for a in ("ppo", "sac", "td3", "tqc", "crossq")
    },
}
#: the per-step learners' benchmark grid, on the id their agents run on
#: (RollerRacerRandomSteadyAxis-v0): RollerRacerRandom-v0's entries of the kind
_STEADY_AXIS_GRID = {
    "ppo": Entry(
        "ppo.yaml", 5, 25_000, "num_envs=16,hyperparams.n_steps=512,total_timesteps=600000"
    ),
    "a2c": Entry("a2c.yaml", 5, 25_000),
    "sac": Entry("sac.yaml", 5, 20_000, "total_timesteps=300000"),
    "td3": Entry("td3.yaml", 5, 20_000),
    "tqc": Entry("tqc.yaml", 5, 20_000, "total_timesteps=300000"),
    "crossq": Entry("crossq.yaml", 5, 20_000, "total_timesteps=300000"),
    "ppo_lstm": Entry("ppo_lstm.yaml", 5, 25_000, "total_timesteps=600000"),
}
#: the teacher-student entries of RollerRacerRandom-v1 (their students run on it as
#: registered): the teacher's advantages over its critic's expected reward (``--relative``),
#: and the waisted stroke as its action (``--waist``)
_TEACHER_GRID = {
    "ppo_teacher_student": Entry("", 5, 0, kind="teacher"),
    "teacher_relative": Entry("", 3, 0, "--relative", kind="teacher"),
    "teacher_waist": Entry("", 5, 0, "--waist", kind="teacher"),
}
#: the prototype tasks' benchmark grid (RollerRacerPrototype-v0's five PPO runs)
_PROTOTYPE_GRID = {
    "ppo": Entry(
        "ppo.yaml",
        5,
        250_000,
        "num_envs=16,hyperparams.n_steps=512,max_episode_steps=15000,total_timesteps=3000000",
    ),
}
#: the goal tasks' benchmark grid: PPO with the goal policy, and SAC relabelled by HER's
#: buffer with 16-step returns (``roller_racer.her.NStepHerReplayBuffer``)
_GOAL_GRID = {
    "ppo": Entry(
        "ppo.yaml",
        5,
        250_000,
        "policy=roller_racer.goal_policies.GoalActorCriticPolicy,policy_kwargs.log_std_init=0.0,"
        "hyperparams.batch_size=512,hyperparams.sde_sample_freq=4,"
        "hyperparams.learning_rate=lin_0.0003,total_timesteps=3000000",
    ),
    "sac-her": Entry(
        "sac.yaml",
        5,
        50_000,
        "policy=roller_racer.goal_policies.GoalSACPolicy,total_timesteps=800000,"
        "hyperparams.buffer_size=800000,hyperparams.learning_starts=12000,"
        "hyperparams.gradient_steps=64,hyperparams.n_steps=1,"
        "hyperparams.replay_buffer_class=NStepHerReplayBuffer,"
        "hyperparams.replay_buffer_kwargs.n_steps=16,hyperparams.replay_buffer_kwargs.gamma=0.999,"
        "hyperparams.replay_buffer_kwargs.n_sampled_goal=4,"
        "hyperparams.replay_buffer_kwargs.goal_selection_strategy=future,"
        "hyperparams.replay_buffer_kwargs.copy_info_dict=true",
    ),
}

#: The task registry: one record per registered id, in the order of the docs' table.
REGISTRY: tuple[Task, ...] = (
    Task(
        "RollerRacer-v0",
        summary="none",
        bound="the best stroke gait's speed (m/s)",
    ),
    Task(
        "RollerRacer-v1",
        dict(_SCORED),
        _STEPS,
        summary="forward progress over the last 100 s / the bound",
        score=Score(
            held_out=Seeds(0, 16),
            selection=Seeds(100_000, 4),
            targets={"median": 0.99, "worst": 0.95},
        ),
        bound="the best stroke gait's speed (m/s)",
        references={
            **{f"{a} of RollerRacer-v0": f"{a}/RollerRacer-v0_1" for a in ALGOS},
            "Table II's best stroke": "nominal_stroke",
        },
        train_set="env_id=RollerRacer-v1,eval.task.episodes=4,eval.select=task.median",
        grid=_NOMINAL_GRID,
    ),
    Task(
        "RollerRacerRandom-v0",
        dict(_RANDOM),
        _STEPS,
        vehicle="every Table II parameter within +-10%, drawn at each reset",
        summary=(
            'forward progress over the last 100 s / that vehicle\'s best stroke (`info["bound"]`)'
        ),
        score=_RANDOM_SCORE,
        bound="the best stroke gait's speed of the episode's vehicle (m/s)",
        references={
            "adaptive stroke (robust10_adaptive)": "robust10_adaptive",
            **{f"{a} of RollerRacer-v0": f"{a}/RollerRacer-v0_1" for a in ALGOS},
            "each vehicle's best stroke": "own_stroke",
            "Table II's best stroke": "nominal_stroke",
        },
        train_set=(
            "env_id=RollerRacerRandom-v0,env.heading_tau=20.0,reward_per_bound.floor=0.3,"
            "eval.robustness.spread=0.1,eval.robustness.vehicles=32,"
            "eval.select=robustness.p10"
        ),
    ),
    Task(
        "RollerRacerRandom-v1",
        {**_RANDOM, "bound_gait": "waisted"},
        _STEPS,
        vehicle="as v0",
        summary="as v0, over that vehicle's best *waisted* stroke (no gait tried beats it)",
        score=_RANDOM_SCORE,
        bound="the best waisted stroke's speed of the episode's vehicle (m/s)",
        references={
            "waisted teacher-student": "ppo_teacher_waist/RollerRacerRandom-v0_1",
            "teacher-student": "ppo_teacher_student/RollerRacerRandom-v0_1",
            **{
                f"{a} (RollerRacerRandomSteadyAxis-v0)": f"{a}/RollerRacerRandomSteadyAxis-v0_1"
                for a in STEADY_AXIS_ALGOS
            },
            "each vehicle's best stroke": "own_stroke",
            "Table II's best stroke": "nominal_stroke",
        },
        train_set=(
            "env_id=RollerRacerRandom-v1,reward_per_bound.floor=0.3,"
            "eval.robustness.spread=0.1,eval.robustness.vehicles=32,"
            "eval.select=robustness.p10"
        ),
        grid=_TEACHER_GRID,
    ),
    Task(
        "RollerRacerRandomSteadyAxis-v0",
        {**_RANDOM, "bound_gait": "waisted", "heading_tau": STEADY_HEADING_TAU},
        _STEPS,
        vehicle="as `RollerRacerRandom-v1`; the reward's axis a 20 s mean heading",
        summary="as `RollerRacerRandom-v1`",
        score=_RANDOM_SCORE,
        bound="the best waisted stroke's speed of the episode's vehicle (m/s)",
        references={
            **{f"{a}": f"{a}/RollerRacerRandomSteadyAxis-v0_1" for a in STEADY_AXIS_ALGOS},
            "each vehicle's best stroke": "own_stroke",
        },
        train_set=(
            "env_id=RollerRacerRandomSteadyAxis-v0,reward_per_bound.floor=0.3,"
            "eval.robustness.spread=0.1,eval.robustness.vehicles=32,"
            "eval.select=robustness.p10"
        ),
        grid=_STEADY_AXIS_GRID,
    ),
    Task(
        "RollerRacerPrototype-v0",
        {
            "domain_randomization": 0.05,
            **PROTOTYPE,
            **_SCORED,
            "score_axis": "start_heading",
            "score_bound": "nominal",
            "min_bound": MIN_BOUND,
        },
        _STEPS,
        vehicle=(
            "Table II within +-5%, with the paper's prototype's imperfections: a hinge offset "
            "within +-0.02 rad per episode, play, sensor noise, 20 ms latency"
        ),
        summary="progress along the start heading over the last 100 s / the nominal bound",
        score=Score(held_out=Seeds(0, 64), selection=Seeds(100_000, 16), targets={"median": 0.95}),
        bound=(
            "the drawn vehicle's best stroke gait's speed (m/s); the score divides by the "
            "nominal (Table II) vehicle's"
        ),
        references={
            "ppo of RollerRacer-v0": "ppo/RollerRacer-v0_1",
            "ppo of RollerRacerRandom-v0": "ppo/RollerRacerRandomSteadyAxis-v0_1",
            "teacher-student of RollerRacerRandom-v0": "ppo_teacher_student/RollerRacerRandom-v0_1",
            "adaptive stroke (robust10_adaptive)": "robust10_adaptive",
            "Table II's best stroke": "nominal_stroke",
        },
        train_set=(
            "env_id=RollerRacerPrototype-v0,env.reward_axis=start_heading,"
            "reward_per_bound.floor=0.3,eval.task.episodes=16,eval.select=task.mean"
        ),
        grid=_PROTOTYPE_GRID,
    ),
    Task(
        "RollerRacerPrototype-v1",
        {
            "domain_randomization": 0.05,
            **PROTOTYPE,
            **_SCORED,
            "score_axis": "start_heading",
            "reward_axis": "start_heading",
            "bound_gait": "waisted",
            "min_bound": MIN_BOUND,
        },
        _STEPS,
        vehicle="as v0; rewarded along the start heading",
        summary="as v0, over that vehicle's best waisted stroke",
        score=Score(held_out=Seeds(0, 64), selection=Seeds(100_000, 16), targets={"median": 0.95}),
        bound="the best waisted stroke's speed of the episode's vehicle (m/s)",
        references={
            "waisted teacher-student of RollerRacerRandom-v0": (
                "ppo_teacher_waist/RollerRacerRandom-v0_1"
            ),
            "each vehicle's best stroke": "own_stroke",
            "Table II's best stroke": "nominal_stroke",
        },
        train_set=(
            "env_id=RollerRacerPrototype-v1,reward_per_bound.floor=0.3,"
            "eval.task.episodes=16,eval.select=task.mean"
        ),
        grid=_PROTOTYPE_GRID,
    ),
    Task(
        "RollerRacerGoal-v0",
        {},
        int(round(GOAL_EPISODE_SECONDS / _DT)),
        entry_point="roller_racer.goal_env:RollerRacerGoalEnv",
        vector_entry_point="roller_racer.goal_env:RollerRacerGoalVectorEnv",
        vehicle="Table II, sent to a goal 5 to 20 m away in any direction (within 0.5 m)",
        summary='`info["time_score"]`: (distance / the straight-line bound) / time',
        score=_GOAL_SCORE,
        bound="the best stroke gait's speed (m/s), the straight line's",
        references={"reference controller (GoalStroke)": "goal_stroke"},
        train_set=(
            "env_id=RollerRacerGoal-v0,max_episode_steps=3000,env.phase_clock=0.4867,"
            "normalize.norm_obs=false,eval.task.episodes=50,eval.select=task.mean"
        ),
        grid=_GOAL_GRID,
    ),
    Task(
        "RollerRacerGoal-v1",
        {"phase_clock": GOAL_PHASE_CLOCK},
        int(round(GOAL_EPISODE_SECONDS / _DT)),
        entry_point="roller_racer.goal_env:RollerRacerGoalEnv",
        vector_entry_point="roller_racer.goal_env:RollerRacerGoalVectorEnv",
        vehicle="as v0, with a phase clock (observations 6-7)",
        summary="as v0",
        score=_GOAL_SCORE,
        bound="the best stroke gait's speed (m/s), the straight line's",
        references={
            "ppo": "ppo/RollerRacerGoal-v1_1",
            "sac-her": "sac/RollerRacerGoal-v1_1",
            "reference controller (GoalStroke)": "goal_stroke",
        },
        train_set=(
            "env_id=RollerRacerGoal-v1,normalize.norm_obs=false,eval.task.episodes=50,"
            "eval.select=task.mean"
        ),
        grid=_GOAL_GRID,
    ),
)


def all() -> tuple[Task, ...]:  # noqa: A001 (MuJoCo Playground's and EnvPool's name)
    """Every registered task's record, in the docs' order (then those ``register`` added)."""
    return tuple((TASKS | GOAL_TASKS)[i] for i in _ORDER)


def get(env_id: str) -> Task:
    """The record of the registered task ``env_id`` (with or without the ``roller_racer:``
    module prefix that ``gym.make`` takes); an id that is not registered is a ValueError
    that lists those that are."""
    if not isinstance(env_id, str):
        raise ValueError(f"a task id is a string, got {env_id!r}")
    key = env_id.removeprefix("roller_racer:")
    task = TASKS.get(key) or GOAL_TASKS.get(key)
    if task is None:
        raise ValueError(f"{env_id!r} is not a registered task; the tasks: {', '.join(_ORDER)}")
    return task


def register(task: Task) -> None:
    """Adds a task: its record to the registry (``get``, ``all``, the benchmark and
    ``robustness --task`` read it) and its id to Gymnasium's registry. A task is its
    record: one on the existing env keywords needs no other code. An id that is taken, or
    a record that is not a ``Task``, is a ValueError."""
    if not isinstance(task, Task):
        raise ValueError(f"a task is a roller_racer.tasks.Task, got {type(task).__name__}")
    name, _, version = task.id.rpartition("-v")
    if not name or not version.isdigit():
        raise ValueError(f"a task id is Name-v<version>, as Gymnasium's, got {task.id!r}")
    if task.id in _ORDER:
        raise ValueError(f"{task.id} is registered already")
    (GOAL_TASKS if task.goal else TASKS)[task.id] = task
    _ORDER.append(task.id)
    _gym_register(task)


def unregister(env_id: str) -> None:
    """Removes a task that ``register`` added (from this registry and Gymnasium's); the
    built-in tasks stay."""
    from gymnasium.envs.registration import registry

    if env_id in (t.id for t in REGISTRY):
        raise ValueError(f"{env_id} is a built-in task: it stays registered")
    get(env_id)
    TASKS.pop(env_id, None)
    GOAL_TASKS.pop(env_id, None)
    _ORDER.remove(env_id)
    registry.pop(env_id, None)


#: keywords that change only the reward, not what a policy observes, how its action acts or
#: how the task scores it: an agent trained with its own value runs on the task as registered
REWARD_ONLY = frozenset({"ctrl_cost_weight"})


def registered_kwargs(env_id: str) -> dict[str, Any]:
    """Every env keyword of ``gym.make(env_id)``: the task's own over the env's defaults."""
    from roller_racer.env import ENV_DEFAULTS
    from roller_racer.goal_env import GOAL_ENV_DEFAULTS

    task = get(env_id)
    return (GOAL_ENV_DEFAULTS if task.goal else ENV_DEFAULTS) | task.kwargs


def runs_on(env_kwargs: dict[str, Any]) -> list[str]:
    """The registered ids on which a policy of these env keywords runs as registered
    (``check_agent``)."""
    return [t.id for t in REGISTRY if not _differences(t.id, env_kwargs)]


def _differences(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    reg = registered_kwargs(env_id)
    return {
        k: (v, reg.get(k))
        for k, v in env_kwargs.items()
        if k not in REWARD_ONLY and k != "domain_randomization" and reg.get(k) != v
    }


def check_agent(env_id: str, env_kwargs: dict[str, Any], what: str = "the agent") -> None:
    """A ValueError unless a policy trained with ``env_kwargs`` runs on ``gym.make(env_id)``
    exactly as registered: every keyword it sets is the task's (keywords of the reward
    alone, ``REWARD_ONLY``, and ``domain_randomization``, which a randomised task sets, are
    not compared). The error names each keyword that differs and the ids it runs on."""
    diff = _differences(env_id, env_kwargs)
    if not diff:
        return
    said = ", ".join(f"{k}={v!r} (the task's: {r!r})" for k, (v, r) in diff.items())
    fits = runs_on(env_kwargs)
    where = f"it runs on {', '.join(fits)}" if fits else "no registered task has them"
    raise ValueError(f"{what} was trained with {said}, which {env_id} does not set: {where}")


def table() -> str:
    """The docs' table of the tasks, from the registry (README.md and docs/tasks.md hold it
    in their section ``tasks-table``)."""
    rows = [
        '| Id | Vehicle | Episode | `info["score"]` at the end | held-out instances |',
        "|---|---|---|---|---|",
    ]
    for t in all():
        held = "" if t.score is None else f"reset seeds {t.score.held_out.first}"
        if t.score is not None:
            held += f"-{t.score.held_out.first + t.score.held_out.count - 1}"
        rows.append(
            f"| `{t.id}` | {t.vehicle} | {t.max_episode_steps} steps ({t.seconds:g} s) | "
            f"{t.summary} | {held} |"
        )
    return "\n".join(rows)


#: every registered drive task (``roller_racer.env``), by id
TASKS: dict[str, Task] = {t.id: t for t in REGISTRY if not t.goal}
#: the registered drive tasks' ids, the nominal one first
ENV_IDS: tuple[str, ...] = tuple(TASKS)
#: the goal-reaching tasks (``roller_racer.goal_env``: a Dict observation, a goal per
#: episode), by id. ``RollerRacerGoal-v0``: the nominal vehicle, goals 5 to 20 m away in any
#: direction, reached within 0.5 m, the dense reward; GOAL_EPISODE_SECONDS episodes.
GOAL_TASKS: dict[str, Task] = {t.id: t for t in REGISTRY if t.goal}
#: the goal-reaching tasks' ids
GOAL_ENV_IDS: tuple[str, ...] = tuple(GOAL_TASKS)
#: every task's id in the docs' order, then those ``register`` added
_ORDER: list[str] = [t.id for t in REGISTRY]


def _gym_register(task: Task) -> None:
    from gymnasium.envs.registration import register, registry

    if task.id not in registry:
        register(
            id=task.id,
            entry_point=task.entry_point,
            vector_entry_point=task.vector_entry_point,
            max_episode_steps=task.max_episode_steps,
            kwargs=dict(task.kwargs),
        )


def register_all() -> None:
    """Registers every task with Gymnasium (once)."""
    for task in all():
        _gym_register(task)
