//! What defines an env: the configuration shared by every env of a batch, its options, and
//! the layouts of the observation and info buffers.

use crate::actuator::ActionMode;
use crate::dynamics::Model;
use crate::error::{check, Result, Shown};
use crate::integrator::largest_stable_step;
use crate::params::{Dynamics, Limits, Params, PARAM_NAMES};

use super::snapshot::Fnv;

/// The axis along which progress is rewarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RewardAxis {
    /// The paper's shifted axis: an exponential moving average of the heading.
    #[default]
    MeanHeading,
    /// World x.
    Fixed,
    /// The heading psi the episode started with, at its reset: a fixed direction of the
    /// episode's own (the observation's heading is then the heading turned since the reset).
    StartHeading,
}

/// The direction along which a scored episode's progress is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScoreAxis {
    /// The mean of the heading psi over the scored part: a straight line in any direction
    /// scores its speed (the measure of `roller-racer robustness`).
    #[default]
    MeanHeading,
    /// The heading psi the episode started with, at its reset: a fixed direction, so that a
    /// vehicle that drifts onto a circle scores only what it covers along it.
    StartHeading,
}

/// The speed a scored episode's progress is divided by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScoreBound {
    /// The episode's own vehicle's bound (the `bound` of its info).
    #[default]
    Vehicle,
    /// The bound of the configured parameters (`params`, around which a randomized vehicle
    /// is drawn): the same yardstick for every episode.
    Nominal,
}

/// The gait family whose best member is the vehicle's bound (`info["bound"]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BoundGait {
    /// The best stroke ([`crate::stroke::optimal_stroke`]).
    #[default]
    Stroke,
    /// The best waisted stroke ([`crate::stroke::optimal_waisted_stroke`]): the stroke's
    /// family widened by a slow waist, the shape of the fastest gaits of slow vehicles.
    Waisted,
}

/// The goal-reaching task's reward, or no goal (the nominal tasks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GoalReward {
    /// No goal: the reward is the progress along the reward axis.
    #[default]
    None,
    /// Each episode has a goal; the reward is the progress toward it, the decrease of P's
    /// distance to the goal over the step per second (m/s), less the control cost.
    Dense,
    /// Each episode has a goal; the reward is -1 at every step that ends farther from it
    /// than `goal_radius`, 0 at the one that reaches it (Gymnasium-Robotics' sparse reward:
    /// no control cost, so that it is a function of the goals alone).
    Sparse,
}

/// What happens to an env whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AutoReset {
    /// Nothing: the caller resets it (a single Gymnasium env).
    Disabled,
    /// Gymnasium's default: the step after the end resets the env and returns the reset
    /// observation with reward 0 and both flags false.
    #[default]
    NextStep,
    /// The ending step resets at once; the last observation goes to `final_obs`
    /// (SB3's convention).
    SameStep,
}

/// Which code steps the envs. Every kernel gives the same bits (see [`crate::simd`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernel {
    /// The widest the CPU runs: AVX2 lanes where it has AVX2, portable lanes otherwise.
    #[default]
    Auto,
    /// One env at a time: the reference the lanes are tested against.
    Scalar,
    /// Lanes of [`WIDTH`] envs compiled for the baseline instruction set (SSE2 on x86-64).
    Portable,
    /// Lanes of [`WIDTH`] envs compiled for AVX2 (portable lanes on CPUs without it).
    Avx2,
}

impl Kernel {
    /// The kernel `Auto` and `Avx2` stand for on this CPU.
    pub fn resolve(self) -> Kernel {
        match self {
            Kernel::Auto | Kernel::Avx2 if has_avx2() => Kernel::Avx2,
            Kernel::Auto | Kernel::Avx2 => Kernel::Portable,
            k => k,
        }
    }
}

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Everything that defines an env, shared by all envs of a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvConfig {
    /// Physical parameters (the base values when domain randomization is on).
    pub params: Params,
    /// Drive limits.
    pub limits: Limits,
    /// Which reduced equation.
    pub dynamics: Dynamics,
    /// Env step (s).
    pub dt: f64,
    /// RK4 substeps per env step.
    pub substeps: u32,
    /// How actions become rates.
    pub action_mode: ActionMode,
    /// The reward's axis.
    pub reward_axis: RewardAxis,
    /// Time constant of the mean-heading axis (s).
    pub heading_tau: f64,
    /// Weight of the control cost a^2.
    pub ctrl_cost_weight: f64,
    /// Half-width of the uniform reset noise on phi, v1 and psi.
    pub reset_noise_scale: f64,
    /// Period T of the phase clock observation, if any (s).
    pub phase_clock: Option<f64>,
    /// Truncation after this many steps, if any.
    pub max_episode_steps: Option<u64>,
    /// Relative spread of each parameter, drawn uniformly at every reset, if any.
    pub domain_randomization: Option<Params>,
    /// The time (s, a whole number of steps) from which each episode's score is measured,
    /// if any: the forward progress from then on over the vehicle's bound ([`info::SCORE`]).
    pub score_from: Option<f64>,
    /// The slowest bound (m/s) a vehicle may have, if any: under domain randomization a
    /// vehicle whose best forward stroke is slower is drawn again (from the same stream).
    pub min_bound: Option<f64>,
    /// The direction along which the score measures progress.
    pub score_axis: ScoreAxis,
    /// The speed the score divides the progress by.
    pub score_bound: ScoreBound,
    /// The gait family whose best member is each vehicle's bound.
    pub bound_gait: BoundGait,
    /// The hinge's offset (rad): its true angle minus the drive's angle. The drive's limits,
    /// its position mode and the observation use the drive's angle; the dynamics the true one.
    pub phi_offset: f64,
    /// Half-width (rad) of a uniform draw of each episode's offset around `phi_offset`, at
    /// each reset (none at 0).
    pub phi_offset_spread: f64,
    /// Play between the drive and the hinge (rad): the hinge holds its angle while the drive
    /// crosses the play, then follows it (a play operator of this half-width, applied at
    /// every substep).
    pub backlash: f64,
    /// The standard deviation of Gaussian noise added to each measured component of every
    /// observation (the six but the phase clock, in their own units), from the env's stream.
    pub obs_noise: f64,
    /// Control steps between a command and the drive: the drive receives at each step the
    /// action issued `action_delay` steps before (0 in an episode's first steps).
    pub action_delay: u32,
    /// The goal-reaching task: each episode draws a goal and ends on reaching it (none: the
    /// nominal tasks, which have no goal).
    pub goal_reward: GoalReward,
    /// The nearest a goal is drawn from P at the reset (m).
    pub goal_min_distance: f64,
    /// The farthest a goal is drawn from P at the reset (m).
    pub goal_max_distance: f64,
    /// How near P must come to the goal to reach it (m).
    pub goal_radius: f64,
    /// Autoreset behaviour.
    pub autoreset: AutoReset,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            params: Params::default(),
            limits: Limits::default(),
            dynamics: Dynamics::Derived,
            dt: 0.02,
            substeps: 4,
            action_mode: ActionMode::Velocity,
            reward_axis: RewardAxis::MeanHeading,
            heading_tau: 1.0,
            ctrl_cost_weight: 1e-4,
            reset_noise_scale: 0.1,
            phase_clock: None,
            max_episode_steps: Some(1000),
            domain_randomization: None,
            score_from: None,
            min_bound: None,
            score_axis: ScoreAxis::MeanHeading,
            score_bound: ScoreBound::Vehicle,
            bound_gait: BoundGait::Stroke,
            phi_offset: 0.0,
            phi_offset_spread: 0.0,
            backlash: 0.0,
            obs_noise: 0.0,
            action_delay: 0,
            goal_reward: GoalReward::None,
            goal_min_distance: 5.0,
            goal_max_distance: 20.0,
            goal_radius: 0.5,
            autoreset: AutoReset::NextStep,
        }
    }
}

/// The most RK4 substeps per env step: a count beyond it is a step that takes seconds (2^31
/// substeps ran for minutes with the GIL released, uninterruptible).
pub const MAX_SUBSTEPS: u32 = 10_000;

/// The largest |phi_offset| and phi_offset_spread (rad): a hinge whose zero is off by more
/// than about 6 degrees is a mounting error, not an imperfection.
pub const MAX_PHI_OFFSET: f64 = 0.1;

/// The largest `backlash` (rad): a play of more than about 6 degrees is a loose joint.
pub const MAX_BACKLASH: f64 = 0.1;

/// The largest `obs_noise` (a standard deviation in each component's units): beyond it the
/// observation of the hinge's angle says nothing about its range.
pub const MAX_OBS_NOISE: f64 = 1.0;

/// The most control steps an action may take to reach the drive (at the default dt, 0.32 s:
/// a servo's and a radio link's latency are a few of them).
pub const MAX_ACTION_DELAY: u32 = 16;

/// The farthest a goal may be drawn (m): at the bound's speed, over an hour away.
pub const MAX_GOAL_DISTANCE: f64 = 10_000.0;

/// Observation layout: [phi, phid, v1, omega, sin(psi - axis), cos(psi - axis)] and, with
/// a phase clock of period T, [sin(2 pi t / T), cos(2 pi t / T)].
pub const OBS_BASE: usize = 6;

/// The observation's components, by name: the first [`OBS_BASE`] always, the last two with
/// a phase clock.
pub const OBS_NAMES: [&str; OBS_BASE + 2] = [
    "phi",
    "phid",
    "v1",
    "omega",
    "sin_psi",
    "cos_psi",
    "sin_clock",
    "cos_clock",
];

/// Info layout: field-major, one row of n values (one per env) per field, so that each
/// field is a contiguous array over the batch (`info[field * n + env]`).
pub mod info {
    /// Hinge x (m).
    pub const X: usize = 0;
    /// Hinge y (m).
    pub const Y: usize = 1;
    /// Speed along the reward axis over the step (m/s): the forward reward term.
    pub const FORWARD: usize = 2;
    /// The control term of the reward, -ctrl_cost_weight * a^2 (reward = forward + this).
    pub const REWARD_CTRL: usize = 3;
    /// 1.0 where the step produced a non-finite state (the step was undone).
    pub const FAILURE: usize = 4;
    /// The vehicle's bound (m/s): the speed of its best stroke gait (the closed form,
    /// [`crate::stroke::optimal_stroke`]); NaN unless `score_from` or `min_bound` is set.
    pub const BOUND: usize = 5;
    /// The episode's score so far: the forward progress since `score_from` (the displacement
    /// of P projected on the mean heading psi over that part, per second) over the bound;
    /// NaN before `score_from`, without one, and where the bound is not positive. At the
    /// episode's end it is the episode's score.
    pub const SCORE: usize = 6;
    /// Number of info fields every env has.
    pub const DIM: usize = 7;
    /// The goal's x in the world (m); this and the rows after it only with a goal
    /// ([`super::EnvConfig::has_goal`]), where the info buffer has [`ALL`] rows.
    pub const GOAL_X: usize = 7;
    /// The goal's y in the world (m).
    pub const GOAL_Y: usize = 8;
    /// P in the episode's start frame (the frame of platform 1 at the reset: origin at P's
    /// start, x along the heading the episode started with), x (m): the achieved goal.
    pub const ACHIEVED_X: usize = 9;
    /// P in the start frame, y (m).
    pub const ACHIEVED_Y: usize = 10;
    /// P in the start frame at the start of the step, x (m): what the dense reward's
    /// progress is measured from.
    pub const BEFORE_X: usize = 11;
    /// P in the start frame at the start of the step, y (m).
    pub const BEFORE_Y: usize = 12;
    /// The goal in the start frame, x (m): the desired goal.
    pub const DESIRED_X: usize = 13;
    /// The goal in the start frame, y (m).
    pub const DESIRED_Y: usize = 14;
    /// P's distance to the goal (m), from the start frame's coordinates.
    pub const DISTANCE: usize = 15;
    /// 1.0 where the step reached the goal (within `goal_radius`).
    pub const SUCCESS: usize = 16;
    /// At the episode's end, its time score: the distance to the goal at the reset over
    /// the configured vehicle's bound, divided by the time taken to reach the goal (0 for
    /// an episode that did not reach it); NaN before the end.
    pub const TIME_SCORE: usize = 17;
    /// Number of info fields with a goal.
    pub const ALL: usize = 18;
    /// The fields' names, in row order (the keys of the Python envs' info dicts).
    pub const NAMES: [&str; DIM] = [
        "x",
        "y",
        "reward_forward",
        "reward_ctrl",
        "numerical_failure",
        "bound",
        "score",
    ];
    /// The goal's fields' names, in row order (rows [`DIM`]..[`ALL`]).
    pub const GOAL_NAMES: [&str; ALL - DIM] = [
        "goal_x",
        "goal_y",
        "achieved_x",
        "achieved_y",
        "before_x",
        "before_y",
        "desired_x",
        "desired_y",
        "distance",
        "is_success",
        "time_score",
    ];
}

impl EnvConfig {
    /// Validates every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.limits.validate(&self.params)?;
        check(
            self.phi_offset.is_finite() && self.phi_offset.abs() <= MAX_PHI_OFFSET,
            "phi_offset",
            self.phi_offset,
            &format!("must be finite, within +-{MAX_PHI_OFFSET} rad"),
        )?;
        check(
            self.phi_offset_spread.is_finite()
                && (0.0..=MAX_PHI_OFFSET).contains(&self.phi_offset_spread),
            "phi_offset_spread",
            self.phi_offset_spread,
            &format!("must be finite, in [0, {MAX_PHI_OFFSET}] rad"),
        )?;
        check(
            self.backlash.is_finite() && (0.0..=MAX_BACKLASH).contains(&self.backlash),
            "backlash",
            self.backlash,
            &format!("must be finite, in [0, {MAX_BACKLASH}] rad (the play's half-width)"),
        )?;
        check(
            self.obs_noise.is_finite() && (0.0..=MAX_OBS_NOISE).contains(&self.obs_noise),
            "obs_noise",
            self.obs_noise,
            &format!("must be finite, in [0, {MAX_OBS_NOISE}] (a standard deviation)"),
        )?;
        check(
            self.action_delay <= MAX_ACTION_DELAY,
            "action_delay",
            self.action_delay as f64,
            &format!("must be in 0..={MAX_ACTION_DELAY} control steps"),
        )?;
        if self.offset_reach() + self.backlash > 0.0 {
            // the hinge's true angle reaches the drive's limit plus the offset's reach and
            // the play: the geometry must hold there too
            self.hinge_limits().validate(&self.params).map_err(|e| {
                // named after the option that widens the range (the offset where there is one)
                let (field, value) = if self.offset_reach() > 0.0 {
                    ("phi_offset", self.phi_offset)
                } else {
                    ("backlash", self.backlash)
                };
                crate::Error::InvalidParameter {
                    field,
                    value,
                    requirement: format!(
                        "the hinge's true angle reaches phi_max + |phi_offset| + \
                         phi_offset_spread + backlash = {} rad, where the vehicle must \
                         still be admissible: {e}",
                        Shown(self.hinge_limits().phi_max)
                    ),
                }
            })?;
        }
        check(
            self.dt.is_finite() && self.dt > 0.0,
            "dt",
            self.dt,
            "must be finite and > 0",
        )?;
        check(
            (1..=MAX_SUBSTEPS).contains(&self.substeps),
            "substeps",
            self.substeps as f64,
            "must be in 1..=10000 (each is an RK4 step of every env)",
        )?;
        // the RK4 substep must lie inside RK4's stability interval for the fastest decay of
        // this vehicle's momentum equation (docs/dynamics.md §12); beyond it the step
        // returns huge finite values instead of failing
        let h = self.dt / self.substeps as f64;
        let h_max = largest_stable_step(
            &Model::new_unchecked(&self.params, self.dynamics),
            &self.hinge_limits(),
        );
        if h > h_max {
            let need = (self.dt / h_max).ceil();
            return Err(crate::Error::InvalidParameter {
                field: "dt",
                value: self.dt,
                requirement: format!(
                    "the RK4 substep dt / substeps = {} s (substeps = {}) is beyond the largest \
                     stable step {} s of these parameters and limits (RK4's stability interval \
                     2.785 over the fastest decay rate of the momentum equation, \
                     docs/dynamics.md §12): lower dt to <= {} s or raise substeps to >= {}",
                    Shown(h),
                    self.substeps,
                    Shown(h_max),
                    Shown(h_max * self.substeps as f64),
                    Shown(need),
                ),
            });
        }
        check(
            self.heading_tau.is_finite() && self.heading_tau > 0.0,
            "heading_tau",
            self.heading_tau,
            "must be finite and > 0",
        )?;
        check(
            self.ctrl_cost_weight.is_finite() && self.ctrl_cost_weight >= 0.0,
            "ctrl_cost_weight",
            self.ctrl_cost_weight,
            "must be finite and >= 0",
        )?;
        check(
            self.reset_noise_scale.is_finite() && self.reset_noise_scale >= 0.0,
            "reset_noise_scale",
            self.reset_noise_scale,
            "must be finite and >= 0",
        )?;
        if let Some(t) = self.phase_clock {
            check(
                t.is_finite() && t > 0.0,
                "phase_clock",
                t,
                "must be finite and > 0",
            )?;
        }
        if let Some(m) = self.max_episode_steps {
            check(m >= 1, "max_episode_steps", m as f64, "must be >= 1")?;
        }
        if let Some(spread) = &self.domain_randomization {
            for (name, v) in PARAM_NAMES.iter().zip(spread.to_array()) {
                check(
                    v.is_finite() && (0.0..1.0).contains(&v),
                    "domain_randomization",
                    v,
                    &format!("the relative spread of {name} must be in [0, 1)"),
                )?;
            }
        }
        if let Some(t) = self.score_from {
            let k = (t / self.dt).round();
            check(
                t.is_finite() && t >= 0.0 && (k * self.dt - t).abs() <= 1e-9 * self.dt.max(t),
                "score_from",
                t,
                &format!(
                    "must be finite, >= 0 and a whole number of steps of dt = {}",
                    Shown(self.dt)
                ),
            )?;
        }
        if let Some(b) = self.min_bound {
            check(
                b.is_finite() && b > 0.0,
                "min_bound",
                b,
                "must be finite and > 0 (m/s)",
            )?;
        }
        check(
            self.goal_radius.is_finite() && self.goal_radius > 0.0,
            "goal_radius",
            self.goal_radius,
            "must be finite and > 0 (m)",
        )?;
        check(
            self.goal_min_distance.is_finite() && self.goal_min_distance > self.goal_radius,
            "goal_min_distance",
            self.goal_min_distance,
            &format!(
                "must be finite and beyond goal_radius = {} m (a goal reached at the reset is \
                 no task)",
                Shown(self.goal_radius)
            ),
        )?;
        check(
            self.goal_max_distance.is_finite()
                && self.goal_max_distance >= self.goal_min_distance
                && self.goal_max_distance <= MAX_GOAL_DISTANCE,
            "goal_max_distance",
            self.goal_max_distance,
            &format!(
                "must be finite, in [goal_min_distance = {}, {MAX_GOAL_DISTANCE}] m",
                Shown(self.goal_min_distance)
            ),
        )?;
        if self.has_goal() && self.reward_axis != RewardAxis::StartHeading {
            return Err(crate::Error::InvalidOption {
                field: "reward_axis",
                message: format!(
                    "must be \"start_heading\" with a goal (goal_reward = {:?}), got {:?}: the \
                     goal is in the episode's start frame, and the observation's heading must \
                     be too",
                    crate::Named::name(self.goal_reward),
                    crate::Named::name(self.reward_axis)
                ),
            });
        }
        Ok(())
    }

    /// Whether each episode has a goal (the goal-reaching task).
    pub fn has_goal(&self) -> bool {
        self.goal_reward != GoalReward::None
    }

    /// Rows of the info buffer: [`info::DIM`], or [`info::ALL`] with a goal.
    pub fn info_dim(&self) -> usize {
        if self.has_goal() {
            info::ALL
        } else {
            info::DIM
        }
    }

    /// The largest |offset| an episode can draw: |phi_offset| + phi_offset_spread (rad).
    pub fn offset_reach(&self) -> f64 {
        self.phi_offset.abs() + self.phi_offset_spread
    }

    /// The limits of the hinge's true angle: the drive's, with the range widened by the
    /// offset's reach and the play (the same limits without either).
    pub fn hinge_limits(&self) -> Limits {
        Limits {
            phi_max: self.limits.phi_max + self.offset_reach() + self.backlash,
            ..self.limits
        }
    }

    /// The step count from which the score is measured, if any.
    pub fn score_from_steps(&self) -> Option<u64> {
        self.score_from.map(|t| (t / self.dt).round() as u64)
    }

    /// Whether each vehicle's bound is computed (at construction and at every reset that
    /// draws a vehicle): for the score, or to redraw slow vehicles.
    pub fn measures_bound(&self) -> bool {
        self.score_from.is_some() || self.min_bound.is_some()
    }

    /// Length of one observation row.
    pub fn obs_dim(&self) -> usize {
        OBS_BASE + if self.phase_clock.is_some() { 2 } else { 0 }
    }

    /// A hash of everything that shapes a state's meaning (all fields but the autoreset
    /// mode), to refuse states taken from a differently configured batch.
    pub fn fingerprint(&self) -> u64 {
        let mut h = Fnv::new();
        for v in self.params.to_array() {
            h.f64(v);
        }
        h.f64(self.limits.phi_max);
        h.f64(self.limits.phid_max);
        h.f64(self.limits.phidd_max);
        h.u64(self.dynamics as u64);
        h.f64(self.dt);
        h.u64(self.substeps as u64);
        h.u64(self.action_mode as u64);
        h.u64(self.reward_axis as u64);
        h.f64(self.heading_tau);
        h.f64(self.ctrl_cost_weight);
        h.f64(self.reset_noise_scale);
        h.f64(self.phase_clock.unwrap_or(-1.0));
        h.u64(self.max_episode_steps.unwrap_or(0));
        match &self.domain_randomization {
            Some(s) => s.to_array().iter().for_each(|&v| h.f64(v)),
            None => h.u64(u64::MAX),
        }
        h.f64(self.score_from.unwrap_or(-1.0));
        h.f64(self.min_bound.unwrap_or(-1.0));
        h.u64(self.score_axis as u64);
        h.u64(self.score_bound as u64);
        h.f64(self.phi_offset);
        h.f64(self.phi_offset_spread);
        h.f64(self.backlash);
        h.f64(self.obs_noise);
        h.u64(self.action_delay as u64);
        h.u64(self.goal_reward as u64);
        h.f64(self.goal_min_distance);
        h.f64(self.goal_max_distance);
        h.f64(self.goal_radius);
        if self.bound_gait != BoundGait::Stroke {
            // (hashed only where set: the default keeps the hashes of before the option)
            h.u64(self.bound_gait as u64);
        }
        h.finish()
    }
}
