//! # roller-racer
//!
//! The Roller Racer, a two-platform nonholonomic vehicle propelled by swinging the hinge
//! between its platforms, as a batched reinforcement-learning environment core in plain
//! Rust (no Python). The physics follows `docs/dynamics.md` of the repository: the reduced
//! equation of Bizyaev, Borisov and Mamaev (2018), eq. (2.6), integrated in momentum form
//! with RK4 while a rate-limited, braking drive moves the joint.
//!
//! ```
//! use roller_racer::{Batch, EnvConfig, StepOutput, info};
//! let mut b = Batch::new(EnvConfig::default(), 4, 0).unwrap();
//! let od = b.obs_dim();
//! let (mut obs, mut inf) = (vec![0f32; 4 * od], vec![0.0; 4 * info::DIM]);
//! b.reset(None, &mut obs, &mut inf).unwrap();
//! let (mut r, mut te, mut tr) = (vec![0.0; 4], vec![false; 4], vec![false; 4]);
//! let out = StepOutput { obs: &mut obs, reward: &mut r, terminated: &mut te,
//!                        truncated: &mut tr, info: &mut inf, final_obs: None };
//! b.step(&[1.0f32, -1.0, 0.5, 0.0], out).unwrap();
//! ```

pub mod actuator;
pub mod analysis;
pub mod batch;
pub mod dynamics;
pub mod error;
pub mod integrator;
pub mod named;
pub mod params;
pub mod render;
pub mod simd;
pub mod stroke;

pub use actuator::{braking_rate, command_rate_lanes, drive_rate, ActionMode};
pub use batch::{
    info, keyword, ActionScalar, AutoReset, Batch, BoundGait, EnvConfig, EnvState, GoalReward,
    Kernel, Keyword, Kind, RewardAxis, ScoreAxis, ScoreBound, StepOutput, Value, KEYWORDS,
    MAX_ACTION_DELAY, MAX_BACKLASH, MAX_GOAL_DISTANCE, MAX_OBS_NOISE, MAX_PHI_OFFSET, MAX_SUBSTEPS,
    OBS_BASE, OBS_NAMES,
};
pub use dynamics::{Model, PhiTerms};
pub use error::{Error, Result};
pub use integrator::{largest_stable_step, rk4_substep, KinState, Trig, RK4_REAL_STABILITY};
pub use named::Named;
pub use params::{Dynamics, Limits, Params, LIMIT_NAMES, PARAM_NAMES, S1_MARGIN};
pub use render::{render_frame, View};
