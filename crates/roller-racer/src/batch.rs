//! The batched environment core: n independent Roller Racers stepped together.
//!
//! State is stored as structure of arrays and stepped in SIMD lanes (see [`crate::simd`]).
//! [`Batch::step`] reads one action per env and writes observations, rewards, terminated,
//! truncated and info into caller-owned slices (so bindings can hand it numpy buffers).
//! Above [`Batch::par_chunk`] envs the calling thread and rayon helper threads share the
//! work; the only allocation of a step is then rayon's one boxed job per helper thread and
//! call (none per env). Each env has its own random stream seeded from its own seed, so
//! results never depend on the batch size, the thread count or the kernel.

use std::sync::Mutex;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::actuator::{command_rate_lanes, ActionMode, Drive};
use crate::dynamics::{Consts, Model, PhiTerms};
use crate::error::{check, Error, Result};
use crate::integrator::{rk4_substep_trig, KinState, Trig};
use crate::params::{Dynamics, Limits, Params, PARAM_NAMES};
use crate::simd::{Real, V};

/// The axis along which progress is rewarded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RewardAxis {
    /// The paper's shifted axis: an exponential moving average of the heading.
    #[default]
    MeanHeading,
    /// World x.
    Fixed,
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
            autoreset: AutoReset::NextStep,
        }
    }
}

/// Observation layout: [phi, phid, v1, omega, sin(psi - axis), cos(psi - axis)] and, with
/// a phase clock of period T, [sin(2 pi t / T), cos(2 pi t / T)].
pub const OBS_BASE: usize = 6;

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
    /// Number of info fields.
    pub const DIM: usize = 5;
}

impl EnvConfig {
    /// Validates every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.limits.validate(&self.params)?;
        check(
            self.dt.is_finite() && self.dt > 0.0,
            "dt",
            self.dt,
            "must be finite and > 0",
        )?;
        check(
            self.substeps >= 1,
            "substeps",
            self.substeps as f64,
            "must be >= 1",
        )?;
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
        Ok(())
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
        h.finish()
    }
}

/// The full state of one env, as read by [`Batch::env_state`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvState {
    /// Momentum p = v1 - beta(phi) phid.
    pub p: f64,
    /// Joint angle (rad).
    pub phi: f64,
    /// Current joint rate held by the drive (rad/s).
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
    models: Vec<Model>,
    p: Vec<f64>,
    phi: Vec<f64>,
    u: Vec<f64>,
    psi: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
    // sin and cos of phi and psi, carried from step to step (set from the library at
    // every reset or state change)
    sphi: Vec<f64>,
    cphi: Vec<f64>,
    spsi: Vec<f64>,
    cpsi: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
    steps: Vec<u64>,
    needs_reset: Vec<bool>,
    rngs: Vec<ChaCha8Rng>,
}

/// Mutable views of the state columns of a range of envs.
struct Lanes<'a> {
    models: &'a mut [Model],
    p: &'a mut [f64],
    phi: &'a mut [f64],
    u: &'a mut [f64],
    psi: &'a mut [f64],
    x: &'a mut [f64],
    y: &'a mut [f64],
    sphi: &'a mut [f64],
    cphi: &'a mut [f64],
    spsi: &'a mut [f64],
    cpsi: &'a mut [f64],
    ax: &'a mut [f64],
    ay: &'a mut [f64],
    steps: &'a mut [u64],
    needs_reset: &'a mut [bool],
    rngs: &'a mut [ChaCha8Rng],
}

macro_rules! split_fields {
    ($s:expr, $mid:expr, $T:ident { $($f:ident),* }) => {{
        $( let $f = $s.$f.split_at_mut($mid); )*
        ($T { $($f: $f.0),* }, $T { $($f: $f.1),* })
    }};
}

impl<'a> Lanes<'a> {
    fn len(&self) -> usize {
        self.p.len()
    }
    fn split_at(self, mid: usize) -> (Lanes<'a>, Lanes<'a>) {
        split_fields!(
            self,
            mid,
            Lanes {
                models,
                p,
                phi,
                u,
                psi,
                x,
                y,
                sphi,
                cphi,
                spsi,
                cpsi,
                ax,
                ay,
                steps,
                needs_reset,
                rngs
            }
        )
    }
}

/// Output views of a range of envs.
struct Outs<'a> {
    obs: &'a mut [f32],
    reward: &'a mut [f64],
    terminated: &'a mut [bool],
    truncated: &'a mut [bool],
    info: InfoRows<'a>,
    final_obs: Option<&'a mut [f32]>,
}

/// The info buffer's rows, one per field.
type InfoRows<'a> = [&'a mut [f64]; info::DIM];

/// A field-major info buffer of `info::DIM * n` values as its rows (n >= 1).
fn info_rows(info: &mut [f64], n: usize) -> InfoRows<'_> {
    let mut rows = info.chunks_exact_mut(n);
    std::array::from_fn(|_| rows.next().unwrap_or_default())
}

/// Writes env i's values of every info field.
#[inline(always)]
fn write_info(rows: &mut InfoRows<'_>, i: usize, values: [f64; info::DIM]) {
    for (row, v) in rows.iter_mut().zip(values) {
        row[i] = v;
    }
}

impl<'a> Outs<'a> {
    fn split_at(self, mid: usize, od: usize) -> (Outs<'a>, Outs<'a>) {
        let (o1, o2) = self.obs.split_at_mut(mid * od);
        let (r1, r2) = self.reward.split_at_mut(mid);
        let (te1, te2) = self.terminated.split_at_mut(mid);
        let (tr1, tr2) = self.truncated.split_at_mut(mid);
        let [a, b, c, d, e] = self.info.map(|r| r.split_at_mut(mid));
        let (i1, i2) = ([a.0, b.0, c.0, d.0, e.0], [a.1, b.1, c.1, d.1, e.1]);
        let (f1, f2) = match self.final_obs {
            Some(f) => {
                let (a, b) = f.split_at_mut(mid * od);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        (
            Outs {
                obs: o1,
                reward: r1,
                terminated: te1,
                truncated: tr1,
                info: i1,
                final_obs: f1,
            },
            Outs {
                obs: o2,
                reward: r2,
                terminated: te2,
                truncated: tr2,
                info: i2,
                final_obs: f2,
            },
        )
    }
}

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
        let ctx = Ctx {
            cfg,
            obs_dim: cfg.obs_dim(),
            h,
            drive: Drive::new(&cfg.limits, h),
            ema_w: 1.0 - (-cfg.dt / cfg.heading_tau).exp(),
            model,
        };
        let n = num_envs;
        let mut b = Self {
            ctx,
            n,
            par_chunk: DEFAULT_PAR_CHUNK,
            kernel: Kernel::Auto,
            models: vec![model; n],
            p: vec![0.0; n],
            phi: vec![0.0; n],
            u: vec![0.0; n],
            psi: vec![0.0; n],
            x: vec![0.0; n],
            y: vec![0.0; n],
            sphi: vec![0.0; n],
            cphi: vec![1.0; n],
            spsi: vec![0.0; n],
            cpsi: vec![1.0; n],
            ax: vec![1.0; n],
            ay: vec![0.0; n],
            steps: vec![0; n],
            needs_reset: vec![false; n],
            rngs: (0..n).map(|_| ChaCha8Rng::seed_from_u64(0)).collect(),
        };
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
        Ok(&self.models[i])
    }

    /// Seeds env i with `seed + i` (wrapping), as Gymnasium's vector envs do.
    pub fn seed(&mut self, seed: u64) {
        for (i, r) in self.rngs.iter_mut().enumerate() {
            *r = ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64));
        }
    }

    /// Seeds env i alone.
    pub fn seed_env(&mut self, i: usize, seed: u64) -> Result<()> {
        self.index(i)?;
        self.rngs[i] = ChaCha8Rng::seed_from_u64(seed);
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

    fn lanes(&mut self) -> Lanes<'_> {
        Lanes {
            models: &mut self.models,
            p: &mut self.p,
            phi: &mut self.phi,
            u: &mut self.u,
            psi: &mut self.psi,
            x: &mut self.x,
            y: &mut self.y,
            sphi: &mut self.sphi,
            cphi: &mut self.cphi,
            spsi: &mut self.spsi,
            cpsi: &mut self.cpsi,
            ax: &mut self.ax,
            ay: &mut self.ay,
            steps: &mut self.steps,
            needs_reset: &mut self.needs_reset,
            rngs: &mut self.rngs,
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
        expect_len("info", info.len(), n * info::DIM)?;
        let ctx = self.ctx;
        let mut lanes = self.lanes();
        let mut rows = info_rows(info, n);
        for i in 0..n {
            if mask.is_none_or(|m| m[i]) {
                reset_env(&ctx, &mut lanes, i);
                write_obs(&ctx, &lanes, i, &mut obs[i * od..(i + 1) * od]);
                write_info(&mut rows, i, reset_info(&lanes, i));
            }
        }
        Ok(())
    }

    /// Writes the current observation of every env.
    pub fn observe(&self, obs: &mut [f32]) -> Result<()> {
        let od = self.ctx.obs_dim;
        expect_len("obs", obs.len(), self.n * od)?;
        for (i, row) in obs.chunks_exact_mut(od).enumerate() {
            let tr = trig_at([&self.sphi, &self.cphi, &self.spsi, &self.cpsi], i);
            let st = [self.p[i], self.phi[i], self.u[i], self.ax[i], self.ay[i]];
            obs_row(&self.ctx, &self.models[i], st, &tr, self.steps[i], row);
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
        expect_len("info", out.info.len(), n * info::DIM)?;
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
        let lanes = self.lanes();
        run(&ctx, lanes, outs, actions, chunk, kernel);
        Ok(())
    }

    /// Times `steps` batch steps of a bang-bang action pattern (reversing every 25 steps)
    /// on a copy of this batch, on a rayon pool of `threads` threads (0: rayon's default);
    /// returns the seconds spent stepping. For benchmarks: no Python, no allocation in the
    /// timed loop.
    pub fn bench(&self, steps: usize, threads: usize) -> Result<f64> {
        let mut b = self.clone();
        let n = self.n;
        let od = self.ctx.obs_dim;
        let (mut obs, mut inf) = (vec![0f32; n * od], vec![0.0; n * info::DIM]);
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
        Ok(trig_at([&self.sphi, &self.cphi, &self.spsi, &self.cpsi], i))
    }

    /// The state of env i.
    pub fn env_state(&self, i: usize) -> Result<EnvState> {
        self.index(i)?;
        Ok(EnvState {
            p: self.p[i],
            phi: self.phi[i],
            u: self.u[i],
            psi: self.psi[i],
            x: self.x[i],
            y: self.y[i],
            axis_x: self.ax[i],
            axis_y: self.ay[i],
            steps: self.steps[i],
            needs_reset: self.needs_reset[i],
        })
    }

    /// Overwrites the state of env i after checking it (finite, within the drive limits,
    /// a unit axis).
    pub fn set_env_state(&mut self, i: usize, s: &EnvState) -> Result<()> {
        self.index(i)?;
        validate_env_state(&self.ctx.cfg, s).map_err(Error::InvalidState)?;
        self.p[i] = s.p;
        self.phi[i] = s.phi;
        self.u[i] = s.u;
        self.psi[i] = s.psi;
        self.x[i] = s.x;
        self.y[i] = s.y;
        (self.sphi[i], self.cphi[i]) = s.phi.sin_cos();
        (self.spsi[i], self.cpsi[i]) = s.psi.sin_cos();
        self.ax[i] = s.axis_x;
        self.ay[i] = s.axis_y;
        self.steps[i] = s.steps;
        self.needs_reset[i] = s.needs_reset;
        Ok(())
    }

    /// The exact state of the whole batch (dynamic state, random streams, per-env
    /// parameters) as bytes, for [`Batch::set_state`] and pickling.
    pub fn get_state(&self) -> Vec<u8> {
        let mut w = Vec::with_capacity(64 + self.n * RECORD_BYTES);
        w.extend_from_slice(MAGIC);
        w.extend_from_slice(&STATE_VERSION.to_le_bytes());
        w.extend_from_slice(&self.ctx.cfg.fingerprint().to_le_bytes());
        w.extend_from_slice(&(self.n as u64).to_le_bytes());
        for i in 0..self.n {
            for v in [
                self.p[i],
                self.phi[i],
                self.u[i],
                self.psi[i],
                self.x[i],
                self.y[i],
                self.ax[i],
                self.ay[i],
                self.sphi[i],
                self.cphi[i],
                self.spsi[i],
                self.cpsi[i],
            ] {
                w.extend_from_slice(&v.to_le_bytes());
            }
            w.extend_from_slice(&self.steps[i].to_le_bytes());
            w.push(self.needs_reset[i] as u8);
            let r = &self.rngs[i];
            w.extend_from_slice(&r.get_seed());
            w.extend_from_slice(&r.get_stream().to_le_bytes());
            w.extend_from_slice(&r.get_word_pos().to_le_bytes());
            for v in self.models[i].params.to_array() {
                w.extend_from_slice(&v.to_le_bytes());
            }
        }
        let mut h = Fnv::new();
        h.bytes(&w);
        w.extend_from_slice(&h.finish().to_le_bytes());
        w
    }

    /// Restores a state from [`Batch::get_state`]. The bytes are checked in full (format,
    /// checksum, configuration, batch size, every value) before anything changes.
    pub fn set_state(&mut self, bytes: &[u8]) -> Result<()> {
        let bad = |m: String| Error::InvalidState(m);
        let expected = HEADER_BYTES + self.n * RECORD_BYTES + 8;
        if bytes.len() < HEADER_BYTES + 8 || &bytes[..4] != MAGIC {
            return Err(bad(
                "not a roller-racer state (bad magic or too short)".into()
            ));
        }
        let mut r = Reader { b: bytes, at: 4 };
        let version = r.u32();
        if version != STATE_VERSION {
            return Err(bad(format!(
                "state format version {version}, expected {STATE_VERSION}"
            )));
        }
        let body = &bytes[..bytes.len() - 8];
        let mut h = Fnv::new();
        h.bytes(body);
        let stored = u64::from_le_bytes(bytes[bytes.len() - 8..].try_into().expect("8 bytes"));
        if h.finish() != stored {
            return Err(bad("checksum mismatch: the state is corrupted".into()));
        }
        if r.u64() != self.ctx.cfg.fingerprint() {
            return Err(bad(
                "the state comes from an env with a different configuration".into(),
            ));
        }
        let n = r.u64();
        if n != self.n as u64 {
            return Err(bad(format!(
                "the state holds {n} envs, this batch has {}",
                self.n
            )));
        }
        if bytes.len() != expected {
            return Err(bad(format!(
                "state has {} bytes, expected {expected}",
                bytes.len()
            )));
        }
        let mut next = self.clone();
        for i in 0..self.n {
            let mut f = [0.0; 12];
            for v in f.iter_mut() {
                *v = r.f64();
            }
            let steps = r.u64();
            let flag = r.byte();
            if flag > 1 {
                return Err(bad(format!("env {i}: bad reset flag {flag}")));
            }
            let s = EnvState {
                p: f[0],
                phi: f[1],
                u: f[2],
                psi: f[3],
                x: f[4],
                y: f[5],
                axis_x: f[6],
                axis_y: f[7],
                steps,
                needs_reset: flag == 1,
            };
            validate_env_state(&self.ctx.cfg, &s).map_err(|m| bad(format!("env {i}: {m}")))?;
            let seed: [u8; 32] = r.take(32).try_into().expect("32 bytes");
            let stream = r.u64();
            let word_pos = u128::from_le_bytes(r.take(16).try_into().expect("16 bytes"));
            let mut pa = [0.0; 12];
            for v in pa.iter_mut() {
                *v = r.f64();
            }
            let params = Params::from_array(pa);
            if self.ctx.cfg.domain_randomization.is_none() && params != self.ctx.cfg.params {
                return Err(bad(format!(
                    "env {i}: parameters differ from the configuration"
                )));
            }
            params
                .validate()
                .and_then(|_| self.ctx.cfg.limits.validate(&params))
                .map_err(|e| bad(format!("env {i}: {e}")))?;
            next.set_env_state(i, &s)?;
            let trig = [f[8], f[9], f[10], f[11]];
            check_trig(trig).map_err(|m| bad(format!("env {i}: {m}")))?;
            [next.sphi[i], next.cphi[i], next.spsi[i], next.cpsi[i]] = trig;
            let mut rng = ChaCha8Rng::from_seed(seed);
            rng.set_stream(stream);
            rng.set_word_pos(word_pos);
            next.rngs[i] = rng;
            next.models[i] = Model::new_unchecked(&params, self.ctx.cfg.dynamics);
        }
        *self = next;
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

fn validate_env_state(cfg: &EnvConfig, s: &EnvState) -> std::result::Result<(), String> {
    let vals = [s.p, s.phi, s.u, s.psi, s.x, s.y, s.axis_x, s.axis_y];
    if vals.iter().any(|v| !v.is_finite()) {
        return Err("non-finite value".into());
    }
    if s.phi.abs() > cfg.limits.phi_max {
        return Err(format!(
            "|phi| = {} exceeds phi_max = {}",
            s.phi.abs(),
            cfg.limits.phi_max
        ));
    }
    if s.u.abs() > cfg.limits.phid_max {
        return Err(format!(
            "|phid| = {} exceeds phid_max = {}",
            s.u.abs(),
            cfg.limits.phid_max
        ));
    }
    let norm = s.axis_x.hypot(s.axis_y);
    if (norm - 1.0).abs() > 1e-9 {
        return Err(format!("the reward axis has norm {norm}, expected 1"));
    }
    Ok(())
}

/// The carried sines and cosines must be finite pairs of unit length. They are not checked
/// against phi and psi: over a long episode psi accumulates the rounding of its sum (half an
/// ulp of |psi| per substep), and the carried values, which drive the dynamics, are the
/// better heading.
fn check_trig(t: [f64; 4]) -> std::result::Result<(), String> {
    let [sphi, cphi, spsi, cpsi] = t;
    for (name, s, c) in [("phi", sphi, cphi), ("psi", spsi, cpsi)] {
        if !(s.is_finite() && c.is_finite()) || (s.hypot(c) - 1.0).abs() > 1e-9 {
            return Err(format!(
                "the carried (sin, cos) of {name} = ({s}, {c}) is not a unit vector"
            ));
        }
    }
    Ok(())
}

/// The most pieces a batch step is cut into for the threads to share.
const MAX_PIECES: usize = 64;

/// The smallest piece (envs): a few microseconds of work.
const PIECE: usize = 128;

/// Steps every env. Batches of at most `chunk` envs, and every batch when there is no
/// other thread, run on the calling thread alone. Larger ones are cut into pieces of about
/// `chunk` envs (a multiple of the lane width) that the calling thread and the other
/// threads of the rayon pool take one by one: the caller starts at once and never waits
/// for a sleeping thread to wake up before working; whoever is free takes the next piece.
fn run<A: ActionScalar>(
    ctx: &Ctx,
    lanes: Lanes<'_>,
    outs: Outs<'_>,
    actions: &[A],
    chunk: usize,
    kernel: Kernel,
) {
    let n = lanes.len();
    // Inside a rayon pool the other threads of that pool help; outside one (a call from
    // Python, say), the threads of a pool kept for this, one fewer than rayon's default, so
    // the caller and its helpers together use the default number of threads.
    let pool = if rayon::current_thread_index().is_some() {
        None
    } else {
        helper_pool()
    };
    let helpers = match pool {
        Some(p) => p.current_num_threads(),
        None if rayon::current_thread_index().is_some() => rayon::current_num_threads() - 1,
        None => 0,
    };
    if n <= chunk || helpers == 0 {
        run_piece(ctx, lanes, outs, actions, kernel);
        return;
    }
    let size = PIECE
        .max(n.div_ceil(MAX_PIECES))
        .next_multiple_of(LANE_ALIGN);
    let pieces: [Mutex<Option<Piece<'_, A>>>; MAX_PIECES] =
        std::array::from_fn(|_| Mutex::new(None));
    let mut rest = (lanes, outs, actions);
    let mut count = 0;
    while rest.0.len() > 0 {
        let k = size.min(rest.0.len());
        let (l1, l2) = rest.0.split_at(k);
        let (o1, o2) = rest.1.split_at(k, ctx.obs_dim);
        let (a1, a2) = rest.2.split_at(k);
        *lock(&pieces[count]) = Some((l1, o1, a1));
        count += 1;
        rest = (l2, o2, a2);
    }
    // The caller takes pieces from the front, the helpers from the back, so the envs one
    // thread steps stay contiguous (no cache line is written by two threads but where the
    // two ends meet).
    let ends = Mutex::new((0, count));
    let take = |front: bool| {
        let mut e = lock(&ends);
        if e.0 == e.1 {
            None
        } else if front {
            e.0 += 1;
            Some(e.0 - 1)
        } else {
            e.1 -= 1;
            Some(e.1)
        }
    };
    let work = |front: bool| {
        while let Some(k) = take(front) {
            if let Some((l, o, a)) = lock(&pieces[k]).take() {
                run_piece(ctx, l, o, a, kernel);
            }
        }
    };
    let spawned = helpers.min(count - 1);
    match pool {
        Some(p) => p.in_place_scope(|s| {
            (0..spawned).for_each(|_| s.spawn(|_| work(false)));
            work(true);
        }),
        None => rayon::in_place_scope(|s| {
            (0..spawned).for_each(|_| s.spawn(|_| work(false)));
            work(true);
        }),
    }
}

/// The threads that help callers from outside any rayon pool: rayon's default number of
/// threads (RAYON_NUM_THREADS or the cores) less one for the caller; none on one core.
fn helper_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        let threads = rayon::current_num_threads().saturating_sub(1);
        (threads > 0)
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("roller-racer-{i}"))
                    .build()
                    .ok()
            })
            .flatten()
    })
    .as_ref()
}

/// Envs, outputs and actions of one piece of a batch step.
type Piece<'a, A> = (Lanes<'a>, Outs<'a>, &'a [A]);

/// Pieces are multiples of this many envs, so lanes of up to this width stay full.
const LANE_ALIGN: usize = 8;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // nothing panics while a piece is held; a poisoned lock still holds its piece
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn run_piece<A: ActionScalar>(
    ctx: &Ctx,
    lanes: Lanes<'_>,
    outs: Outs<'_>,
    actions: &[A],
    kernel: Kernel,
) {
    let (mut l, mut o) = (lanes, outs);
    match kernel {
        Kernel::Scalar => {
            for i in 0..l.len() {
                step_at::<f64, A>(ctx, &mut l, &mut o, actions, i);
            }
        }
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => {
            // SAFETY: `Kernel::resolve` returns Avx2 only where the CPU has AVX2.
            unsafe { step_range_avx2(ctx, &mut l, &mut o, actions) }
        }
        _ => step_range::<V, A>(ctx, &mut l, &mut o, actions),
    }
}

/// Steps a range of envs in lanes of `T::LANES`, the remainder one at a time.
#[inline(always)]
fn step_range<T: Real, A: ActionScalar>(
    ctx: &Ctx,
    l: &mut Lanes<'_>,
    o: &mut Outs<'_>,
    actions: &[A],
) {
    let n = l.len();
    let full = n - n % T::LANES;
    for i0 in (0..full).step_by(T::LANES) {
        step_at::<T, A>(ctx, l, o, actions, i0);
    }
    for i in full..n {
        step_at::<f64, A>(ctx, l, o, actions, i);
    }
}

/// AVX registers per lane group (4 envs each).
#[cfg(target_arch = "x86_64")]
const AVX_REGS: usize = 1;

/// [`step_range`] compiled for AVX2.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn step_range_avx2<A: ActionScalar>(
    ctx: &Ctx,
    l: &mut Lanes<'_>,
    o: &mut Outs<'_>,
    actions: &[A],
) {
    step_range::<crate::simd::avx::Avx<AVX_REGS>, A>(ctx, l, o, actions)
}

#[inline]
fn uniform(rng: &mut ChaCha8Rng, half_width: f64) -> f64 {
    half_width * (2.0 * rng.random::<f64>() - 1.0)
}

fn reset_env(ctx: &Ctx, l: &mut Lanes<'_>, i: usize) {
    let cfg = &ctx.cfg;
    let rng = &mut l.rngs[i];
    if let Some(spread) = &cfg.domain_randomization {
        // Redraw until the geometry is admissible (the drive's limits need S1 > 0); with
        // moderate spreads the first draw always is.
        let base = cfg.params.to_array();
        let sp = spread.to_array();
        let mut params = cfg.params;
        for _ in 0..64 {
            let mut v = base;
            for (x, s) in v.iter_mut().zip(sp) {
                *x *= 1.0 + uniform(rng, s);
            }
            let cand = Params::from_array(v);
            if cand.validate().is_ok() && cfg.limits.validate(&cand).is_ok() {
                params = cand;
                break;
            }
        }
        l.models[i] = Model::new_unchecked(&params, cfg.dynamics);
    }
    let s = cfg.reset_noise_scale;
    let phi = uniform(rng, s).clamp(-cfg.limits.phi_max, cfg.limits.phi_max);
    let v1 = uniform(rng, s);
    let psi = uniform(rng, s);
    l.p[i] = v1; // at rest the rate is 0, so p = v1
    l.phi[i] = phi;
    l.u[i] = 0.0;
    l.psi[i] = psi;
    l.x[i] = 0.0;
    l.y[i] = 0.0;
    (l.sphi[i], l.cphi[i]) = phi.sin_cos();
    (l.spsi[i], l.cpsi[i]) = psi.sin_cos();
    let (ax, ay) = match cfg.reward_axis {
        RewardAxis::MeanHeading => (psi.cos(), psi.sin()),
        RewardAxis::Fixed => (1.0, 0.0),
    };
    l.ax[i] = ax;
    l.ay[i] = ay;
    l.steps[i] = 0;
    l.needs_reset[i] = false;
}

/// The carried sines and cosines of the envs `at..at + T::LANES` from the columns
/// [sin phi, cos phi, sin psi, cos psi].
#[inline(always)]
fn trig_at<T: Real>(cols: [&[f64]; 4], at: usize) -> Trig<T> {
    let [sphi, cphi, spsi, cpsi] = cols;
    Trig {
        sphi: T::load(sphi, at),
        cphi: T::load(cphi, at),
        spsi: T::load(spsi, at),
        cpsi: T::load(cpsi, at),
    }
}

fn write_obs(ctx: &Ctx, l: &Lanes<'_>, i: usize, row: &mut [f32]) {
    let st = [l.p[i], l.phi[i], l.u[i], l.ax[i], l.ay[i]];
    let tr = trig_at([l.sphi, l.cphi, l.spsi, l.cpsi], i);
    obs_row(ctx, &l.models[i], st, &tr, l.steps[i], row);
}

/// One observation row from (p, phi, u, axis_x, axis_y), the sines and cosines of phi and
/// psi, and the step count.
fn obs_row(ctx: &Ctx, model: &Model, st: [f64; 5], tr: &Trig, steps: u64, row: &mut [f32]) {
    let [p, phi, u, ax, ay] = st;
    let t = model.terms_sc(tr.sphi, tr.cphi);
    let vals = obs_values(&t, p, phi, u, tr, ax, ay);
    write_obs_row(ctx, vals, steps, row);
}

/// The observation's values but the phase clock: [phi, phid, v1, omega, sin, cos of the
/// heading relative to the axis], from the angle terms at phi.
#[inline(always)]
fn obs_values<T: Real>(t: &PhiTerms<T>, p: T, phi: T, u: T, tr: &Trig<T>, ax: T, ay: T) -> [T; 6] {
    let v1 = p + t.beta * u;
    let omega = t.omega(u, v1);
    let (sp, cp) = (tr.spsi, tr.cpsi);
    [
        phi,
        u,
        v1,
        omega,
        sp * ax - cp * ay, // sin(psi - axis angle)
        cp * ax + sp * ay, // cos(psi - axis angle)
    ]
}

#[inline(always)]
fn write_obs_row(ctx: &Ctx, vals: [f64; 6], steps: u64, row: &mut [f32]) {
    for (o, v) in row.iter_mut().zip(vals) {
        *o = v as f32;
    }
    if let Some(period) = ctx.cfg.phase_clock {
        let t = steps as f64 * ctx.cfg.dt;
        let (s, c) = (std::f64::consts::TAU * t / period).sin_cos();
        row[6] = s as f32;
        row[7] = c as f32;
    }
}

/// The info values of env i just after its reset.
fn reset_info(l: &Lanes<'_>, i: usize) -> [f64; info::DIM] {
    [l.x[i], l.y[i], 0.0, 0.0, 0.0]
}

/// One env step of the envs `i0..i0 + T::LANES`: the numerics in lanes, then each env's
/// bookkeeping (commit or undo, outputs, episode end, autoreset) one by one.
#[inline(always)]
fn step_at<T: Real, A: ActionScalar>(
    ctx: &Ctx,
    l: &mut Lanes<'_>,
    o: &mut Outs<'_>,
    actions: &[A],
    i0: usize,
) {
    let cfg = &ctx.cfg;
    let lim = &cfg.limits;
    let k: Consts<T> = if cfg.domain_randomization.is_none() {
        Consts::splat(ctx.model.consts())
    } else {
        Consts::gather(|j| l.models[i0 + j].consts())
    };
    let start = KinState {
        p: T::load(l.p, i0),
        phi: T::load(l.phi, i0),
        psi: T::load(l.psi, i0),
        x: T::load(l.x, i0),
        y: T::load(l.y, i0),
    };
    // carried from the last step; renormalized here, so the terms and the observation
    // that end this step see the same values the next step starts from
    let mut tr = trig_at::<T>([l.sphi, l.cphi, l.spsi, l.cpsi], i0).renormalized();
    let action = T::from_fn(|j| actions[i0 + j].to_f64());
    let mut s = start;
    let mut u = T::load(l.u, i0);
    let u_cmd = command_rate_lanes(cfg.action_mode, action, s.phi, lim, cfg.dt);
    let mut terms = k.terms_sc(tr.sphi, tr.cphi);
    let (lo, hi) = (T::splat(-lim.phi_max), T::splat(lim.phi_max));
    for _ in 0..cfg.substeps {
        u = ctx.drive.rate_lanes(u, u_cmd, s.phi);
        rk4_substep_trig(&k, &mut s, &mut tr, &mut terms, u, ctx.h);
        // The braking clip keeps phi inside the range exactly; this only removes rounding.
        s.phi = s.phi.clamp_to(lo, hi);
    }
    let (ax0, ay0) = (T::load(l.ax, i0), T::load(l.ay, i0));
    let forward = ((s.x - start.x) * ax0 + (s.y - start.y) * ay0) / cfg.dt;
    let (ax, ay) = match cfg.reward_axis {
        RewardAxis::MeanHeading => {
            let (sp, cp) = (tr.spsi, tr.cpsi);
            let (nx, ny) = (ax0 + (cp - ax0) * ctx.ema_w, ay0 + (sp - ay0) * ctx.ema_w);
            let norm = (nx * nx + ny * ny).sqrt(); // both components are at most 1
                                                   // Heading reversed against the axis within one step: keep the old axis.
            let tiny = T::splat(1e-12);
            (
                T::gt_select(norm, tiny, nx / norm, ax0),
                T::gt_select(norm, tiny, ny / norm, ay0),
            )
        }
        RewardAxis::Fixed => (ax0, ay0),
    };
    let a = action.clamp_to(T::splat(-1.0), T::splat(1.0));
    let ctrl = a * cfg.ctrl_cost_weight * a;
    let vals = obs_values(&terms, s.p, s.phi, u, &tr, ax, ay);
    let n = T::LANES;
    let ended = [
        s.p, s.phi, s.psi, s.x, s.y, forward, ax, ay, tr.sphi, tr.cphi, tr.spsi, tr.cpsi,
    ];
    // x * 0 is 0 where x is finite and NaN otherwise: one test for every value and lane
    // (plain indexing here and below: no std adaptor that might stay a call outside the
    // AVX2 copy of this function)
    let mut zero = T::splat(0.0);
    #[allow(clippy::needless_range_loop)]
    for e in 0..ended.len() {
        zero = zero + ended[e] * 0.0;
    }
    let all_finite = (-zero.abs()).all_ge(0.0);
    // the lanes' values as arrays, for the per-env writes
    let obs = [
        vals[0].to_array(),
        vals[1].to_array(),
        vals[2].to_array(),
        vals[3].to_array(),
        vals[4].to_array(),
        vals[5].to_array(),
    ];
    if all_finite && !l.needs_reset[i0..i0 + n].contains(&true) {
        // the common case: commit every lane at once
        let [p, phi, psi, x, y, _, ax, ay, sphi, cphi, spsi, cpsi] = ended;
        p.store(l.p, i0);
        phi.store(l.phi, i0);
        u.store(l.u, i0);
        psi.store(l.psi, i0);
        x.store(l.x, i0);
        y.store(l.y, i0);
        sphi.store(l.sphi, i0);
        cphi.store(l.cphi, i0);
        spsi.store(l.spsi, i0);
        cpsi.store(l.cpsi, i0);
        ax.store(l.ax, i0);
        ay.store(l.ay, i0);
        (forward - ctrl).store(o.reward, i0);
        x.store(o.info[info::X], i0);
        y.store(o.info[info::Y], i0);
        forward.store(o.info[info::FORWARD], i0);
        (T::splat(0.0) - ctrl).store(o.info[info::REWARD_CTRL], i0);
        T::splat(0.0).store(o.info[info::FAILURE], i0);
        #[allow(clippy::needless_range_loop)]
        for j in 0..n {
            let i = i0 + j;
            l.steps[i] += 1;
            let od = ctx.obs_dim;
            let row = [
                obs[0][j], obs[1][j], obs[2][j], obs[3][j], obs[4][j], obs[5][j],
            ];
            write_obs_row(ctx, row, l.steps[i], &mut o.obs[i * od..(i + 1) * od]);
            o.terminated[i] = false;
            let truncated = cfg.max_episode_steps.is_some_and(|m| l.steps[i] >= m);
            o.truncated[i] = truncated;
            if truncated {
                end_episode(ctx, l, o, i);
            }
        }
        return;
    }
    // the rare case (an env to reset or a non-finite value): one env at a time
    let rest = [
        s.p, s.phi, s.psi, u, ax, ay, tr.sphi, tr.cphi, tr.spsi, tr.cpsi, s.x, s.y, forward, ctrl,
    ]
    .map(T::to_array);
    for j in 0..n {
        let end = EnvEnd {
            kin: KinState {
                p: rest[0][j],
                phi: rest[1][j],
                psi: rest[2][j],
                x: rest[10][j],
                y: rest[11][j],
            },
            trig: [rest[6][j], rest[7][j], rest[8][j], rest[9][j]],
            u: rest[3][j],
            forward: rest[12][j],
            axis: (rest[4][j], rest[5][j]),
            ctrl: rest[13][j],
            obs: obs.map(|c| c[j]),
        };
        finish_env(ctx, l, o, i0 + j, &end);
    }
}

/// What ends an episode: per the autoreset mode, mark the env for a reset at the next step
/// or reset it now (keeping the last observation in `final_obs`).
#[inline(always)]
fn end_episode(ctx: &Ctx, l: &mut Lanes<'_>, o: &mut Outs<'_>, i: usize) {
    let od = ctx.obs_dim;
    match ctx.cfg.autoreset {
        AutoReset::Disabled => {}
        AutoReset::NextStep => l.needs_reset[i] = true,
        AutoReset::SameStep => {
            let obs = &mut o.obs[i * od..(i + 1) * od];
            if let Some(f) = o.final_obs.as_deref_mut() {
                f[i * od..(i + 1) * od].copy_from_slice(obs);
            }
            reset_env(ctx, l, i);
            write_obs(ctx, l, i, obs);
        }
    }
}

/// One env's state at the end of a step, before it is committed.
struct EnvEnd {
    kin: KinState,
    trig: [f64; 4],
    u: f64,
    forward: f64,
    axis: (f64, f64),
    ctrl: f64,
    obs: [f64; 6],
}

#[inline(always)]
fn finish_env(ctx: &Ctx, l: &mut Lanes<'_>, o: &mut Outs<'_>, i: usize, e: &EnvEnd) {
    let cfg = &ctx.cfg;
    let od = ctx.obs_dim;
    let obs = &mut o.obs[i * od..(i + 1) * od];
    if l.needs_reset[i] {
        // this env's numbers are discarded: the step after an episode's end resets it
        reset_env(ctx, l, i);
        write_obs(ctx, l, i, obs);
        write_info(&mut o.info, i, reset_info(l, i));
        o.reward[i] = 0.0;
        o.terminated[i] = false;
        o.truncated[i] = false;
        return;
    }
    let s = &e.kin;
    let (ax, ay) = e.axis;
    let [sphi, cphi, spsi, cpsi] = e.trig;
    let finite = [
        s.p, s.phi, s.psi, s.x, s.y, e.forward, ax, ay, sphi, cphi, spsi, cpsi,
    ]
    .iter()
    .all(|v| v.is_finite());
    l.steps[i] += 1;
    let (reward, terminated, failure) = if finite {
        l.p[i] = s.p;
        l.phi[i] = s.phi;
        l.u[i] = e.u;
        l.psi[i] = s.psi;
        l.x[i] = s.x;
        l.y[i] = s.y;
        l.sphi[i] = sphi;
        l.cphi[i] = cphi;
        l.spsi[i] = spsi;
        l.cpsi[i] = cpsi;
        l.ax[i] = ax;
        l.ay[i] = ay;
        write_obs_row(ctx, e.obs, l.steps[i], obs);
        (e.forward - e.ctrl, false, false)
    } else {
        // Never continue from a non-finite state: keep the last finite one, end the episode.
        write_obs(ctx, l, i, obs);
        (0.0, true, true)
    };
    let truncated = cfg.max_episode_steps.is_some_and(|m| l.steps[i] >= m);
    let forward = if failure { 0.0 } else { e.forward };
    let failure = if failure { 1.0 } else { 0.0 };
    write_info(
        &mut o.info,
        i,
        [l.x[i], l.y[i], forward, 0.0 - e.ctrl, failure],
    );
    o.reward[i] = reward;
    o.terminated[i] = terminated;
    o.truncated[i] = truncated;
    if terminated || truncated {
        end_episode(ctx, l, o, i);
    }
}

const MAGIC: &[u8; 4] = b"RRST";
const STATE_VERSION: u32 = 2;
const HEADER_BYTES: usize = 4 + 4 + 8 + 8;
const RECORD_BYTES: usize = 12 * 8 + 8 + 1 + 32 + 8 + 16 + 12 * 8;

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, k: usize) -> &'a [u8] {
        let s = &self.b[self.at..self.at + k];
        self.at += k;
        s
    }
    fn byte(&mut self) -> u8 {
        self.take(1)[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
}

/// FNV-1a, 64 bit: a checksum, not a cryptographic hash.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn finish(&self) -> u64 {
        self.0
    }
}
