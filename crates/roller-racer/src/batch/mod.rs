//! The batched environment core: n independent Roller Racers stepped together.
//!
//! State is stored as structure of arrays (one field-major buffer, [`columns`]) and stepped
//! in SIMD lanes (see [`crate::simd`]). [`Batch::step`] reads one action per env and writes
//! observations, rewards, terminated, truncated and info into caller-owned slices (so
//! bindings can hand it numpy buffers). Above [`Batch::par_chunk`] envs the calling thread
//! and rayon helper threads share the work ([`threads`]); the only allocation of a step is
//! then rayon's one boxed job per helper thread and call (none per env). Each env has its
//! own random stream seeded from its own seed, so results never depend on the batch size,
//! the thread count or the kernel.
//!
//! Files: [`config`] (what defines an env), [`keywords`] (its constructor keywords), [`columns`] (the state and its views),
//! [`step`] (one env step), [`threads`] (sharing a step), [`snapshot`] (the exact state as
//! bytes).

mod columns;
mod config;
mod keywords;
mod snapshot;
mod step;
mod threads;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::actuator::Drive;
use crate::dynamics::Model;
use crate::error::{check, Error, Result, Shown};
use crate::integrator::Trig;

use columns::{info_rows, row, write_info, Columns, Outs};
pub use config::{
    info, AutoReset, BoundGait, EnvConfig, GoalReward, Kernel, RewardAxis, ScoreAxis, ScoreBound,
    MAX_ACTION_DELAY, MAX_BACKLASH, MAX_GOAL_DISTANCE, MAX_OBS_NOISE, MAX_PHI_OFFSET, MAX_SUBSTEPS,
    OBS_BASE, OBS_NAMES,
};
pub use keywords::{keyword, Keyword, Kind, Value, KEYWORDS};
use snapshot::validate_env_state;
use step::{obs_row, reset_env, reset_info, state_in_f32_range, write_goal_reset_info, write_obs};
use threads::run;

/// The full state of one env, as read by [`Batch::env_state`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvState {
    /// Momentum p = v1 - beta(phi) phid.
    pub p: f64,
    /// Joint angle (rad): the hinge's true angle (the drive's angle plus the episode's
    /// offset, [`Batch::phi_offset`]).
    pub phi: f64,
    /// Current joint rate held by the drive (rad/s): with `backlash`, the drive's rate, which
    /// the hinge follows only once the drive has crossed the play.
    pub u: f64,
    /// Heading of platform 1 (rad).
    pub psi: f64,
    /// Hinge x (m).
    pub x: f64,
    /// Hinge y (m).
    pub y: f64,
    /// Reward axis, unit vector x component.
    pub axis_x: f64,
    /// Reward axis, unit vector y component.
    pub axis_y: f64,
    /// Steps since the last reset.
    pub steps: u64,
    /// Whether the next step resets this env (NextStep autoreset).
    pub needs_reset: bool,
}

impl EnvState {
    /// The state rows of this state (in the order of [`row`]), with the library's sines and
    /// cosines of phi and psi.
    fn rows(&self) -> [f64; row::DIM] {
        let mut v = [0.0; row::DIM];
        v[row::P] = self.p;
        v[row::PHI] = self.phi;
        v[row::U] = self.u;
        v[row::PSI] = self.psi;
        v[row::X] = self.x;
        v[row::Y] = self.y;
        v[row::AX] = self.axis_x;
        v[row::AY] = self.axis_y;
        (v[row::SPHI], v[row::CPHI]) = self.phi.sin_cos();
        (v[row::SPSI], v[row::CPSI]) = self.psi.sin_cos();
        // with backlash: the drive at the hinge's angle, taking it along at its rate
        v[row::UH] = self.u;
        v
    }

    /// The state held in rows (the carried sines and cosines are not part of it).
    fn from_rows(v: [f64; row::DIM], steps: u64, needs_reset: bool) -> Self {
        Self {
            p: v[row::P],
            phi: v[row::PHI],
            u: v[row::U],
            psi: v[row::PSI],
            x: v[row::X],
            y: v[row::Y],
            axis_x: v[row::AX],
            axis_y: v[row::AY],
            steps,
            needs_reset,
        }
    }
}

/// Scalars accepted as actions.
pub trait ActionScalar: Copy + Send + Sync {
    /// The value as f64.
    fn to_f64(self) -> f64;
}
impl ActionScalar for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
}
impl ActionScalar for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}

/// Caller-owned output buffers of one batch step: row-major observations (one row per env),
/// field-major info (one row per field, see [`info`]).
pub struct StepOutput<'a> {
    /// n * obs_dim observations.
    pub obs: &'a mut [f32],
    /// n rewards.
    pub reward: &'a mut [f64],
    /// n terminated flags.
    pub terminated: &'a mut [bool],
    /// n truncated flags.
    pub truncated: &'a mut [bool],
    /// info::DIM * n info values, field-major.
    pub info: &'a mut [f64],
    /// With SameStep autoreset: n * obs_dim, the last observation of envs that ended
    /// (rows of other envs are left as they were).
    pub final_obs: Option<&'a mut [f32]>,
}

/// Per-batch constants derived from the config.
#[derive(Debug, Clone, Copy)]
struct Ctx {
    cfg: EnvConfig,
    obs_dim: usize,
    h: f64,
    drive: Drive,
    ema_w: f64,
    /// The model of the configured parameters, which every env runs with when the
    /// parameters are not randomized.
    model: Model,
    /// The bound of the configured parameters (m/s) where bounds are measured or there is a
    /// goal (its time score's yardstick), else 0.
    bound: f64,
    /// The step count from which the score is measured, if any.
    score_from: Option<u64>,
}

/// n Roller Racers stepped together.
#[derive(Debug, Clone)]
pub struct Batch {
    ctx: Ctx,
    n: usize,
    /// Batches no larger than this run on the calling thread alone; larger ones are shared
    /// with the helper threads in pieces of at least 128 envs.
    pub par_chunk: usize,
    /// Which code steps the envs.
    pub kernel: Kernel,
    state: Columns,
}

/// The most env steps one [`Batch::bench`] call runs (about 20 minutes on one core).
pub const MAX_BENCH_ENV_STEPS: f64 = 1e10;

/// Default [`Batch::par_chunk`].
pub const DEFAULT_PAR_CHUNK: usize = 256;

impl Batch {
    /// `num_envs` envs at rest at the origin (call [`Batch::reset`] before stepping);
    /// env i is seeded with `seed + i`.
    pub fn new(cfg: EnvConfig, num_envs: usize, seed: u64) -> Result<Self> {
        cfg.validate()?;
        check(num_envs >= 1, "num_envs", num_envs as f64, "must be >= 1")?;
        let model = Model::new(&cfg.params, cfg.dynamics)?;
        let h = cfg.dt / cfg.substeps as f64;
        let bound = if cfg.measures_bound() || cfg.has_goal() {
            // (the stroke, and the bound: the waisted search starts from the stroke's optimum)
            let (stroke, bound) = match cfg.bound_gait {
                BoundGait::Stroke => {
                    let s = crate::stroke::optimal_stroke(&model, &cfg.limits, 0.0)?.speed;
                    (s, s)
                }
                BoundGait::Waisted => {
                    let o = crate::stroke::optimal_waisted_stroke(&model, &cfg.limits)?;
                    (o.stroke.speed, o.speed)
                }
            };
            if let Some(m) = cfg.min_bound {
                check(
                    stroke >= m,
                    "min_bound",
                    m,
                    &format!(
                        "must not exceed the bound of the configured parameters, {} m/s \
                         (their best stroke): no vehicle could be kept",
                        Shown(stroke)
                    ),
                )?;
            }
            bound
        } else {
            0.0
        };
        let ctx = Ctx {
            cfg,
            obs_dim: cfg.obs_dim(),
            h,
            drive: Drive::new(&cfg.limits, h),
            ema_w: 1.0 - (-cfg.dt / cfg.heading_tau).exp(),
            model,
            bound,
            score_from: cfg.score_from_steps(),
        };
        let mut b = Self {
            ctx,
            n: num_envs,
            par_chunk: DEFAULT_PAR_CHUNK,
            kernel: Kernel::Auto,
            state: Columns::new(num_envs, model, cfg.action_delay as usize)?,
        };
        if cfg.phi_offset != 0.0 {
            // at rest with the drive at its zero: the hinge is at the offset
            let mut envs = b.state.view();
            for i in 0..num_envs {
                let mut v = envs.values_at(i);
                v[row::PHI] = cfg.phi_offset;
                v[row::OFFSET] = cfg.phi_offset;
                (v[row::SPHI], v[row::CPHI]) = cfg.phi_offset.sin_cos();
                envs.set_values(i, v);
            }
        }
        b.seed(seed);
        Ok(b)
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.n
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.ctx.cfg
    }

    /// Length of one observation row.
    pub fn obs_dim(&self) -> usize {
        self.ctx.obs_dim
    }

    /// The model (parameters) env i runs with now.
    pub fn model(&self, i: usize) -> Result<&Model> {
        self.index(i)?;
        Ok(&self.state.models[i])
    }

    /// Seeds env i with `seed + i` (wrapping), as Gymnasium's vector envs do.
    pub fn seed(&mut self, seed: u64) {
        for (i, r) in self.state.rngs.iter_mut().enumerate() {
            *r = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64));
        }
    }

    /// Seeds env i alone.
    pub fn seed_env(&mut self, i: usize, seed: u64) -> Result<()> {
        self.index(i)?;
        self.state.rngs[i] = ChaCha8Rng::seed_from_u64(seed);
        Ok(())
    }

    fn index(&self, i: usize) -> Result<()> {
        if i < self.n {
            Ok(())
        } else {
            Err(Error::IndexOutOfRange {
                index: i,
                num_envs: self.n,
            })
        }
    }

    /// Resets the envs where `mask` is true (all when `None`) and writes their
    /// observation and info rows; rows of other envs are left as they were.
    pub fn reset(
        &mut self,
        mask: Option<&[bool]>,
        obs: &mut [f32],
        info: &mut [f64],
    ) -> Result<()> {
        let (n, od) = (self.n, self.ctx.obs_dim);
        expect_len("mask", mask.map_or(n, |m| m.len()), n)?;
        expect_len("obs", obs.len(), n * od)?;
        expect_len("info", info.len(), n * self.info_dim())?;
        let ctx = self.ctx;
        let chosen: Vec<bool> = (0..n).map(|i| mask.is_none_or(|m| m[i])).collect();
        let mut envs = self.state.view();
        let saved: Vec<_> = (0..n)
            .filter(|&i| chosen[i])
            .map(|i| (i, envs.save(i)))
            .collect();
        if ctx.cfg.measures_bound() && ctx.cfg.domain_randomization.is_some() {
            // each drawn vehicle's bound takes a fraction of a second: the threads share them
            threads::each_env(self.state.view(), &chosen, |one| reset_env(&ctx, one, 0));
        } else {
            for &(i, _) in &saved {
                reset_env(&ctx, &mut envs, i);
            }
        }
        let mut envs = self.state.view();
        // every reset is checked before any output is written; a refused one undoes them all
        if let Some(&(i, _)) = saved
            .iter()
            .find(|(i, _)| !state_in_f32_range(&ctx, &envs, *i))
        {
            for (j, s) in saved {
                envs.restore(j, s);
            }
            return Err(Error::InvalidParameter {
                field: "reset_noise_scale",
                value: ctx.cfg.reset_noise_scale,
                requirement: format!(
                    "env {i} would start from a state whose observation is not finite in \
                     float32 (|v1| or |omega| too large for these parameters); the reset \
                     was refused and changed nothing"
                ),
            });
        }
        let mut rows = info_rows(info, n);
        for &(i, _) in &saved {
            write_obs(&ctx, &envs, i, &mut obs[i * od..(i + 1) * od]);
            write_info(&mut rows, i, reset_info(&ctx, &envs, i));
            write_goal_reset_info(&ctx, &envs, &mut rows, i);
        }
        Ok(())
    }

    /// Rows of the info buffer of [`Batch::reset`] and [`Batch::step`]: [`info::DIM`], or
    /// [`info::ALL`] with a goal.
    pub fn info_dim(&self) -> usize {
        self.ctx.cfg.info_dim()
    }

    /// Writes the info of each env where `mask` is true as its reset wrote it, from its
    /// state now (the info of an episode's start, for an env that a same-step autoreset has
    /// just reset); rows of other envs are left as they were.
    pub fn reset_info_of(&mut self, mask: &[bool], info: &mut [f64]) -> Result<()> {
        let n = self.n;
        expect_len("mask", mask.len(), n)?;
        expect_len("info", info.len(), n * self.info_dim())?;
        let mut rows = info_rows(info, n);
        let ctx = self.ctx;
        let envs = self.state.view();
        for i in (0..n).filter(|&i| mask[i]) {
            write_info(&mut rows, i, reset_info(&ctx, &envs, i));
            write_goal_reset_info(&ctx, &envs, &mut rows, i);
        }
        Ok(())
    }

    /// Writes the current observation of every env.
    pub fn observe(&self, obs: &mut [f32]) -> Result<()> {
        let od = self.ctx.obs_dim;
        expect_len("obs", obs.len(), self.n * od)?;
        for (i, row) in obs.chunks_exact_mut(od).enumerate() {
            let (st, model) = (&self.state, &self.state.models[i]);
            obs_row(&self.ctx, model, st.values_at(i), st.steps[i], row);
        }
        Ok(())
    }

    /// Advances every env by one env step. Actions are checked first: a wrong length or a
    /// non-finite action returns an error and changes nothing.
    pub fn step<A: ActionScalar>(&mut self, actions: &[A], out: StepOutput<'_>) -> Result<()> {
        let (n, od) = (self.n, self.ctx.obs_dim);
        expect_len("actions", actions.len(), n)?;
        expect_len("obs", out.obs.len(), n * od)?;
        expect_len("reward", out.reward.len(), n)?;
        expect_len("terminated", out.terminated.len(), n)?;
        expect_len("truncated", out.truncated.len(), n)?;
        expect_len("info", out.info.len(), n * self.info_dim())?;
        if let Some(f) = &out.final_obs {
            expect_len("final_obs", f.len(), n * od)?;
        }
        if let Some((index, a)) = actions
            .iter()
            .enumerate()
            .find(|(_, a)| !a.to_f64().is_finite())
        {
            return Err(Error::NonFiniteAction {
                index,
                value: a.to_f64(),
            });
        }
        let ctx = self.ctx;
        let chunk = self.par_chunk.max(1);
        let outs = Outs {
            obs: out.obs,
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            info: info_rows(out.info, n),
            final_obs: out.final_obs,
        };
        let kernel = self.kernel.resolve();
        run(&ctx, self.state.view(), outs, actions, chunk, kernel);
        Ok(())
    }

    /// Times `steps` batch steps of a bang-bang action pattern (reversing every 25 steps)
    /// on a copy of this batch, on a rayon pool of `threads` threads (0: rayon's default);
    /// returns the seconds spent stepping. For benchmarks: no Python, no allocation in the
    /// timed loop.
    pub fn bench(&self, steps: usize, threads: usize) -> Result<f64> {
        let n = self.n;
        // the GIL is released while this runs, so a run of hours could not be interrupted
        check(
            steps >= 1 && steps.saturating_mul(n) as f64 <= MAX_BENCH_ENV_STEPS,
            "steps",
            steps as f64,
            &format!("must be >= 1, with steps * num_envs <= 1e10 (num_envs = {n})"),
        )?;
        let mut b = self.clone();
        let od = self.ctx.obs_dim;
        let (mut obs, mut inf) = (vec![0f32; n * od], vec![0.0; n * self.info_dim()]);
        let (mut r, mut te, mut tr) = (vec![0.0; n], vec![false; n], vec![false; n]);
        let mut fin = vec![0f32; n * od];
        let fwd: Vec<f32> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 0.7 }).collect();
        let back: Vec<f32> = fwd.iter().map(|a| -a).collect();
        let same = self.ctx.cfg.autoreset == AutoReset::SameStep;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::InvalidOption {
                field: "threads",
                message: e.to_string(),
            })?;
        pool.install(|| {
            let t0 = std::time::Instant::now();
            for k in 0..steps {
                let acts = if (k / 25) % 2 == 0 { &fwd } else { &back };
                let out = StepOutput {
                    obs: &mut obs,
                    reward: &mut r,
                    terminated: &mut te,
                    truncated: &mut tr,
                    info: &mut inf,
                    final_obs: if same { Some(&mut fin) } else { None },
                };
                b.step(acts, out)?;
            }
            Ok(t0.elapsed().as_secs_f64())
        })
    }

    /// The sines and cosines of phi and psi env i carries from step to step (the library's
    /// values at every reset and state change, advanced by angle addition in between).
    pub fn carried_trig(&self, i: usize) -> Result<Trig> {
        self.index(i)?;
        let v = self.state.values_at(i);
        Ok(Trig {
            sphi: v[row::SPHI],
            cphi: v[row::CPHI],
            spsi: v[row::SPSI],
            cpsi: v[row::CPSI],
        })
    }

    /// Each env's bound as the info reports it ([`info::BOUND`]: the best stroke's speed of
    /// the vehicle it runs now, NaN where bounds are not measured).
    pub fn bounds(&self) -> Vec<f64> {
        (0..self.n)
            .map(|i| step::info_bound(&self.ctx, &self.state.values_at(i)))
            .collect()
    }

    /// The hinge's offset in env i's episode (rad): its true angle ([`EnvState::phi`]) less
    /// the drive's angle, which the observation reports.
    pub fn phi_offset(&self, i: usize) -> Result<f64> {
        self.index(i)?;
        Ok(self.state.values_at(i)[row::OFFSET])
    }

    /// The state of env i.
    pub fn env_state(&self, i: usize) -> Result<EnvState> {
        self.index(i)?;
        let st = &self.state;
        Ok(EnvState::from_rows(
            st.values_at(i),
            st.steps[i],
            st.needs_reset[i],
        ))
    }

    /// Overwrites the state of env i after checking it (finite, within the drive limits,
    /// a unit axis). What the env's episode drew (its bound and offset) and the score's
    /// measurement stay.
    pub fn set_env_state(&mut self, i: usize, s: &EnvState) -> Result<()> {
        self.index(i)?;
        let offset = self.state.values_at(i)[row::OFFSET];
        validate_env_state(&self.ctx.cfg, s, offset).map_err(Error::InvalidState)?;
        let ctx = self.ctx;
        let mut envs = self.state.view();
        let saved = envs.save(i);
        let mut v = s.rows();
        let now = envs.values_at(i);
        for r in row::EPISODE {
            v[r] = now[r]; // the vehicle's bound and the score's measurement stay
        }
        envs.set_values(i, v);
        envs.steps[i] = s.steps;
        envs.needs_reset[i] = s.needs_reset;
        if !state_in_f32_range(&ctx, &envs, i) {
            envs.restore(i, saved);
            return Err(Error::InvalidState(format!(
                "env {i}: the state's observation (v1, omega) is not finite in float32"
            )));
        }
        Ok(())
    }
}

fn expect_len(what: &'static str, got: usize, expected: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(Error::ShapeMismatch {
            what,
            got,
            expected,
        })
    }
}
