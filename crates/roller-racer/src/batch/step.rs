//! One env step: the numerics in SIMD lanes, then each env's bookkeeping (commit or undo,
//! outputs, episode end, autoreset); and the reset of one env.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::actuator::command_rate_lanes;
use crate::dynamics::{Consts, Model, PhiTerms};
use crate::integrator::{largest_stable_step, rk4_substep_trig, KinState, Trig};
use crate::params::Params;
use crate::simd::{Real, V};
use crate::stroke::{optimal_stroke, optimal_waisted_stroke};

use super::columns::{row, write_info, EnvRange, Outs};
use super::config::{info, AutoReset, BoundGait, GoalReward, RewardAxis, ScoreAxis, ScoreBound};
use super::{ActionScalar, Ctx, Kernel, OBS_BASE};

/// Steps one piece of a batch with the kernel asked for.
pub(super) fn run_piece<A: ActionScalar>(
    ctx: &Ctx,
    envs: EnvRange<'_>,
    outs: Outs<'_>,
    actions: &[A],
    kernel: Kernel,
) {
    let (mut l, mut o) = (envs, outs);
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
    l: &mut EnvRange<'_>,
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
    l: &mut EnvRange<'_>,
    o: &mut Outs<'_>,
    actions: &[A],
) {
    step_range::<crate::simd::avx::Avx<AVX_REGS>, A>(ctx, l, o, actions)
}

#[inline]
fn uniform(rng: &mut ChaCha8Rng, half_width: f64) -> f64 {
    half_width * (2.0 * rng.random::<f64>() - 1.0)
}

/// Six standard normal draws from `rng` (Box-Muller on three pairs of uniforms).
#[inline]
fn standard_normals(rng: &mut ChaCha8Rng) -> [f64; OBS_BASE] {
    let mut z = [0.0; OBS_BASE];
    for pair in z.chunks_exact_mut(2) {
        let u1 = 1.0 - rng.random::<f64>(); // in (0, 1]: its log is finite
        let u2 = rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        (pair[0], pair[1]) = (r * c, r * s);
    }
    z
}

/// With `obs_noise`, draws the sensor noise of env i's next observation from its stream and
/// keeps it in its rows (so that observing the env again reads the same values); returns it.
#[inline(always)]
fn draw_noise(ctx: &Ctx, l: &mut EnvRange<'_>, i: usize) -> [f64; OBS_BASE] {
    let z = standard_normals(&mut l.rngs[i]).map(|z| z * ctx.cfg.obs_noise);
    for (k, v) in z.iter().enumerate() {
        l.rows[row::NOISE + k][i] = *v;
    }
    z
}

/// The observation's six measured values plus their noise, where there is noise.
#[inline(always)]
fn noisy(ctx: &Ctx, vals: [f64; OBS_BASE], noise: [f64; OBS_BASE]) -> [f64; OBS_BASE] {
    if ctx.cfg.obs_noise > 0.0 {
        std::array::from_fn(|k| vals[k] + noise[k])
    } else {
        vals
    }
}

/// The bound of a vehicle and its best stroke's speed (the closed form): (stroke, bound),
/// the bound the best stroke's or, with `BoundGait::Waisted`, the best waisted stroke's; None
/// where the search failed.
pub(super) fn bound_of(
    model: &Model,
    limits: &crate::params::Limits,
    gait: BoundGait,
) -> Option<(f64, f64)> {
    let b = match gait {
        BoundGait::Stroke => optimal_stroke(model, limits, 0.0)
            .ok()
            .map(|o| (o.speed, o.speed)),
        BoundGait::Waisted => optimal_waisted_stroke(model, limits)
            .ok()
            .map(|o| (o.stroke.speed, o.speed)),
    };
    b.filter(|(s, v)| s.is_finite() && v.is_finite())
}

pub(super) fn reset_env(ctx: &Ctx, l: &mut EnvRange<'_>, i: usize) {
    let cfg = &ctx.cfg;
    let rng = &mut l.rngs[i];
    let mut bound = ctx.bound;
    if let Some(spread) = &cfg.domain_randomization {
        // Redraw until the geometry is admissible (the drive's limits need S1 > 0), the
        // RK4 substep is stable for the drawn vehicle (docs/dynamics.md §12) and, with
        // `min_bound`, the vehicle has a forward stroke at least that fast; with moderate
        // spreads the first draw nearly always is. After 64 draws: the base vehicle.
        let h = cfg.dt / cfg.substeps as f64;
        let hinge = cfg.hinge_limits(); // the true angle's range (the drive's, with an offset)
        let base = cfg.params.to_array();
        let sp = spread.to_array();
        let mut drawn = None;
        for _ in 0..64 {
            let mut v = base;
            for (x, s) in v.iter_mut().zip(sp) {
                *x *= 1.0 + uniform(rng, s);
            }
            let cand = Params::from_array(v);
            if cand.validate().is_err() || hinge.validate(&cand).is_err() {
                continue;
            }
            let model = Model::new_unchecked(&cand, cfg.dynamics);
            let stable = largest_stable_step(&model, &hinge) >= h; // false for NaN
            if !stable {
                continue;
            }
            let b = if cfg.measures_bound() {
                // `min_bound` is on the best stroke: the same vehicles whatever the bound
                match bound_of(&model, &cfg.limits, cfg.bound_gait) {
                    Some((s, b)) if cfg.min_bound.is_none_or(|m| s >= m) => b,
                    _ => continue,
                }
            } else {
                ctx.bound
            };
            drawn = Some((cand, b));
            break;
        }
        let params;
        (params, bound) = drawn.unwrap_or((cfg.params, ctx.bound));
        l.models[i] = Model::new_unchecked(&params, cfg.dynamics);
    }
    // the episode's offset (drawn only with a spread, so that without one the stream is
    // the same as without the option)
    let offset = if cfg.phi_offset_spread > 0.0 {
        cfg.phi_offset + uniform(rng, cfg.phi_offset_spread)
    } else {
        cfg.phi_offset
    };
    let s = cfg.reset_noise_scale;
    // the noise is on the drive's angle, within its limits; the hinge's is off by the offset
    let phi = uniform(rng, s).clamp(-cfg.limits.phi_max, cfg.limits.phi_max) + offset;
    let v1 = uniform(rng, s);
    let psi = uniform(rng, s);
    let mut v = [0.0; row::DIM]; // at the origin, at rest
    v[row::P] = v1; // at rest the rate is 0, so p = v1
    v[row::PHI] = phi;
    v[row::OFFSET] = offset;
    if cfg.obs_noise > 0.0 {
        // the first observation's sensor noise, after the state's
        let z = standard_normals(rng);
        for (k, z) in z.into_iter().enumerate() {
            v[row::NOISE + k] = z * cfg.obs_noise;
        }
    }
    if cfg.has_goal() {
        // the goal: its distance within [goal_min_distance, goal_max_distance] and its
        // bearing from platform 1's heading, both uniform, drawn after everything else (so
        // that without a goal the stream is as it was)
        let (lo, hi) = (cfg.goal_min_distance, cfg.goal_max_distance);
        let d0 = lo + (hi - lo) * rng.random::<f64>();
        let bearing = std::f64::consts::TAU * rng.random::<f64>();
        let (sg, cg) = (psi + bearing).sin_cos();
        (v[row::GX], v[row::GY], v[row::GD0]) = (d0 * cg, d0 * sg, d0);
    }
    v[row::PSI] = psi;
    (v[row::SPHI], v[row::CPHI]) = phi.sin_cos();
    (v[row::SPSI], v[row::CPSI]) = psi.sin_cos();
    (v[row::AX], v[row::AY]) = match cfg.reward_axis {
        RewardAxis::MeanHeading | RewardAxis::StartHeading => (psi.cos(), psi.sin()),
        RewardAxis::Fixed => (1.0, 0.0),
    };
    // the score's x0, y0 (the origin) and sum of psi start at 0; its fixed axis is the
    // heading the episode starts with
    if cfg.score_axis == ScoreAxis::StartHeading {
        v[row::SCORE_PSI] = psi;
    }
    // (the configured vehicle's bound is the goal's yardstick, but the row is the drawn
    // vehicle's, and only where bounds are measured)
    v[row::BOUND] = if cfg.measures_bound() { bound } else { 0.0 };
    l.set_values(i, v);
    l.steps[i] = 0;
    l.needs_reset[i] = false;
    l.queue(i).fill(0.0); // nothing is on its way to the drive yet
}

/// A point of the world in env i's start frame (the frame of platform 1 at the reset:
/// origin at P's start, the origin of the world, and x along the heading the episode
/// started with, the reward axis of `reward_axis="start_heading"`, which a goal requires).
#[inline(always)]
fn in_start_frame(l: &EnvRange<'_>, i: usize, x: f64, y: f64) -> [f64; 2] {
    let (ax, ay) = (l.rows[row::AX][i], l.rows[row::AY][i]);
    [x * ax + y * ay, y * ax - x * ay]
}

/// The distance between two points of the start frame, as the Python envs'
/// `compute_reward` computes it (the same operations, so the same bits).
#[inline(always)]
fn distance(to: [f64; 2], from: [f64; 2]) -> f64 {
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    (dx * dx + dy * dy).sqrt()
}

/// With a goal: env i's reward and goal rows of the info for the step just committed, which
/// took P from `before` (world) to where it is now, with control cost `ctrl`; `failed`: the
/// step was not finite (undone, the episode ends, reward 0), `truncated`: the episode ends
/// by its time limit. Returns whether the step reached the goal.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn goal_step(
    ctx: &Ctx,
    l: &EnvRange<'_>,
    o: &mut Outs<'_>,
    i: usize,
    before: [f64; 2],
    ctrl: f64,
    failed: bool,
    truncated: bool,
) -> bool {
    let cfg = &ctx.cfg;
    let r = &l.rows;
    let achieved = in_start_frame(l, i, r[row::X][i], r[row::Y][i]);
    let before = in_start_frame(l, i, before[0], before[1]);
    let desired = in_start_frame(l, i, r[row::GX][i], r[row::GY][i]);
    let d = distance(desired, achieved);
    let reached = !failed && d <= cfg.goal_radius;
    let reward = match cfg.goal_reward {
        _ if failed => 0.0,
        GoalReward::Dense => (distance(desired, before) - d) / cfg.dt - ctrl,
        // (no control cost: the reward is the goals' alone, as HER relabels it)
        GoalReward::Sparse | GoalReward::None => {
            if d > cfg.goal_radius {
                -1.0
            } else {
                0.0
            }
        }
    };
    let time_score = if reached {
        time_score(ctx, r[row::GD0][i], l.steps[i])
    } else if failed || truncated {
        0.0
    } else {
        f64::NAN
    };
    o.reward[i] = reward;
    let rows = [
        r[row::GX][i],
        r[row::GY][i],
        achieved[0],
        achieved[1],
        before[0],
        before[1],
        desired[0],
        desired[1],
        d,
        if reached { 1.0 } else { 0.0 },
        time_score,
    ];
    for (k, v) in rows.into_iter().enumerate() {
        o.info[info::DIM + k][i] = v;
    }
    reached
}

/// The time score of an episode that reached its goal, `d0` from its start, in `steps`
/// steps: d0 over the configured vehicle's bound (the time the bound's speed would take on
/// a straight line) divided by the time taken; NaN where the bound is not positive.
#[inline(always)]
fn time_score(ctx: &Ctx, d0: f64, steps: u64) -> f64 {
    if ctx.bound > 0.0 {
        (d0 / ctx.bound) / (steps as f64 * ctx.cfg.dt)
    } else {
        f64::NAN
    }
}

/// With a goal: env i's goal rows of the info as its reset writes them, from its state now
/// (no step yet: P is where it was before, the goal not reached, no time score).
pub(super) fn write_goal_reset_info(
    ctx: &Ctx,
    l: &EnvRange<'_>,
    rows: &mut super::columns::InfoRows<'_>,
    i: usize,
) {
    if !ctx.cfg.has_goal() {
        return;
    }
    let r = &l.rows;
    let achieved = in_start_frame(l, i, r[row::X][i], r[row::Y][i]);
    let desired = in_start_frame(l, i, r[row::GX][i], r[row::GY][i]);
    let values = [
        r[row::GX][i],
        r[row::GY][i],
        achieved[0],
        achieved[1],
        achieved[0],
        achieved[1],
        desired[0],
        desired[1],
        distance(desired, achieved),
        0.0,
        f64::NAN,
    ];
    for (k, v) in values.into_iter().enumerate() {
        rows[info::DIM + k][i] = v;
    }
}

/// The actions the drive receives at this step, of the envs `i0..i0 + T::LANES`: the ones
/// issued now, or with a delay the ones issued `delay` steps ago (each env's slot `k % delay`
/// at its step k, which takes the action issued now in exchange). Each is clipped to
/// [-1, 1], as the drive takes it.
#[inline(always)]
fn drive_actions<T: Real, A: ActionScalar>(l: &mut EnvRange<'_>, actions: &[A], i0: usize) -> T {
    let d = l.delay;
    if d == 0 {
        return T::from_fn(|j| actions[i0 + j].to_f64());
    }
    T::from_fn(|j| {
        let i = i0 + j;
        let slot = (l.steps[i] % d as u64) as usize;
        let now = actions[i].to_f64().clamp(-1.0, 1.0);
        std::mem::replace(&mut l.queue(i)[slot], now)
    })
}

/// Advances env i's score measurement by the step just committed (its step count already
/// counted) and returns its score: the forward progress since step `score_from` — the
/// displacement of P projected on the score's axis (the mean of psi over that part, or the
/// heading at reset) — per second, over the bound (the vehicle's or the configured one's);
/// NaN before that step, without a score, and where the bound is not positive.
#[inline(always)]
pub(super) fn score_step(ctx: &Ctx, l: &mut EnvRange<'_>, i: usize) -> f64 {
    let Some(k0) = ctx.score_from else {
        return f64::NAN;
    };
    let k = l.steps[i];
    let r = &mut l.rows;
    let mean = ctx.cfg.score_axis == ScoreAxis::MeanHeading;
    if k <= k0 {
        if k == k0 {
            r[row::X0][i] = r[row::X][i];
            r[row::Y0][i] = r[row::Y][i];
            if mean {
                r[row::SCORE_PSI][i] = 0.0;
            }
        }
        return f64::NAN;
    }
    if mean {
        r[row::SCORE_PSI][i] += r[row::PSI][i];
    }
    progress_over_bound(
        ctx,
        [r[row::X][i], r[row::Y][i]],
        [r[row::X0][i], r[row::Y0][i]],
        r[row::SCORE_PSI][i],
        k - k0,
        r[row::BOUND][i],
    )
}

/// The forward progress from `from` to `to` over `m` steps, per second, along the score's
/// axis (from `score_psi`, the row [`row::SCORE_PSI`]), over the score's bound (the
/// vehicle's, `bound`, or the configured one's); NaN where that bound is not positive.
#[inline(always)]
fn progress_over_bound(
    ctx: &Ctx,
    to: [f64; 2],
    from: [f64; 2],
    score_psi: f64,
    m: u64,
    bound: f64,
) -> f64 {
    let m = m as f64;
    let h = match ctx.cfg.score_axis {
        ScoreAxis::MeanHeading => score_psi / m,
        ScoreAxis::StartHeading => score_psi,
    };
    let bound = match ctx.cfg.score_bound {
        ScoreBound::Vehicle => bound,
        ScoreBound::Nominal => ctx.bound,
    };
    if bound > 0.0 {
        let (s, c) = h.sin_cos();
        let d = (to[0] - from[0]) * c + (to[1] - from[1]) * s;
        d / (m * ctx.cfg.dt) / bound
    } else {
        f64::NAN
    }
}

/// The score held in an env's rows at step count `k` (see [`score_step`]).
#[inline(always)]
pub(super) fn score_of(ctx: &Ctx, v: &[f64; row::DIM], k: u64) -> f64 {
    match ctx.score_from {
        Some(k0) if k > k0 => {
            let (to, from) = ([v[row::X], v[row::Y]], [v[row::X0], v[row::Y0]]);
            progress_over_bound(ctx, to, from, v[row::SCORE_PSI], k - k0, v[row::BOUND])
        }
        _ => f64::NAN,
    }
}

/// The bound as the info reports it: NaN where it is not measured.
#[inline(always)]
pub(super) fn info_bound(ctx: &Ctx, v: &[f64; row::DIM]) -> f64 {
    if ctx.cfg.measures_bound() {
        v[row::BOUND]
    } else {
        f64::NAN
    }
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

pub(super) fn write_obs(ctx: &Ctx, l: &EnvRange<'_>, i: usize, row: &mut [f32]) {
    obs_row(ctx, &l.models[i], l.values_at(i), l.steps[i], row);
}

/// One observation row from an env's state rows and its step count.
pub(super) fn obs_row(ctx: &Ctx, model: &Model, v: [f64; row::DIM], steps: u64, out: &mut [f32]) {
    let tr = Trig {
        sphi: v[row::SPHI],
        cphi: v[row::CPHI],
        spsi: v[row::SPSI],
        cpsi: v[row::CPSI],
    };
    let t = model.terms_sc(tr.sphi, tr.cphi);
    let (ax, ay) = (v[row::AX], v[row::AY]);
    let (phi, uh) = if ctx.cfg.backlash > 0.0 {
        // the drive's angle is the hinge's (in the drive's frame) plus the play's gap; v1 and
        // omega move with the hinge's own rate
        (v[row::PHI] - v[row::OFFSET] + v[row::GAP], v[row::UH])
    } else {
        (v[row::PHI] - v[row::OFFSET], v[row::U])
    };
    let vals = obs_values(&t, v[row::P], phi, v[row::U], uh, &tr, ax, ay);
    let noise = std::array::from_fn(|k| v[row::NOISE + k]);
    write_obs_row(ctx, noisy(ctx, vals, noise), steps, out);
}

/// The observation's values but the phase clock: [phi, phid, v1, omega, sin, cos of the
/// heading relative to the axis], from the angle terms at the hinge's true angle; `phi` and
/// `u` are the drive's angle and rate (the true angle less the offset, and the play's gap),
/// the ones the drive's sensor reads; `uh` is the hinge's own rate (`u` without backlash).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn obs_values<T: Real>(
    t: &PhiTerms<T>,
    p: T,
    phi: T,
    u: T,
    uh: T,
    tr: &Trig<T>,
    ax: T,
    ay: T,
) -> [T; 6] {
    let v1 = p + t.beta * uh;
    let omega = t.omega(uh, v1);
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
pub(super) fn reset_info(ctx: &Ctx, l: &EnvRange<'_>, i: usize) -> [f64; info::DIM] {
    let v = l.values_at(i);
    let score = score_of(ctx, &v, l.steps[i]);
    [
        v[row::X],
        v[row::Y],
        0.0,
        0.0,
        0.0,
        info_bound(ctx, &v),
        score,
    ]
}

/// One env step of the envs `i0..i0 + T::LANES`: the numerics in lanes, then each env's
/// bookkeeping (commit or undo, outputs, episode end, autoreset) one by one.
#[inline(always)]
fn step_at<T: Real, A: ActionScalar>(
    ctx: &Ctx,
    l: &mut EnvRange<'_>,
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
        p: T::load(l.rows[row::P], i0),
        phi: T::load(l.rows[row::PHI], i0),
        psi: T::load(l.rows[row::PSI], i0),
        x: T::load(l.rows[row::X], i0),
        y: T::load(l.rows[row::Y], i0),
    };
    // carried from the last step; renormalized here, so the terms and the observation
    // that end this step see the same values the next step starts from
    let mut tr = trig_at::<T>(l.trig_rows(), i0).renormalized();
    // what the policy issued now (its control cost) and what the drive receives
    let issued = T::from_fn(|j| actions[i0 + j].to_f64());
    let action = drive_actions::<T, A>(l, actions, i0);
    let mut s = start;
    let mut u = T::load(l.rows[row::U], i0);
    // The drive works in its own angle, the hinge's true angle less the offset. (Without an
    // offset, phi - 0 and phi_max + 0 are phi and phi_max to the bit.)
    let offset = T::load(l.rows[row::OFFSET], i0);
    // the drive's angle at the start: with backlash, the hinge's plus the play's gap
    let drive0 = if cfg.backlash == 0.0 {
        s.phi - offset
    } else {
        s.phi - offset + T::load(l.rows[row::GAP], i0)
    };
    let u_cmd = command_rate_lanes(cfg.action_mode, action, drive0, lim, cfg.dt);
    let mut terms = k.terms_sc(tr.sphi, tr.cphi);
    // with backlash: the play's gap (the drive's angle less the hinge's) and the hinge's rate
    let (mut gap, mut uh) = (T::splat(0.0), u);
    if cfg.backlash == 0.0 {
        let (lo, hi) = (
            T::splat(-lim.phi_max) + offset,
            T::splat(lim.phi_max) + offset,
        );
        for _ in 0..cfg.substeps {
            u = ctx.drive.rate_lanes(u, u_cmd, s.phi - offset);
            rk4_substep_trig(&k, &mut s, &mut tr, &mut terms, u, ctx.h);
            // The braking clip keeps phi inside the range exactly; this only removes rounding.
            s.phi = s.phi.clamp_to(lo, hi);
        }
        uh = u;
    } else {
        // The play operator at every substep: the drive moves by its rate; the hinge (in the
        // drive's frame) moves only as far as it must to stay within +-backlash of it, at the
        // constant rate that gets it there over the substep; p carries across the change of
        // the hinge's rate, so v1 jumps by beta times it (the impulsive limit).
        let b = T::splat(cfg.backlash);
        let (dlo, dhi) = (T::splat(-lim.phi_max), T::splat(lim.phi_max));
        let mut drive = drive0;
        for _ in 0..cfg.substeps {
            u = ctx.drive.rate_lanes(u, u_cmd, drive);
            drive = (drive + u * ctx.h).clamp_to(dlo, dhi);
            let hinge = s.phi - offset;
            let to = hinge.clamp_to(drive - b, drive + b);
            uh = (to - hinge) / ctx.h;
            rk4_substep_trig(&k, &mut s, &mut tr, &mut terms, uh, ctx.h);
            s.phi = s.phi.clamp_to(dlo - b + offset, dhi + b + offset);
        }
        gap = drive - (s.phi - offset);
    }
    let (ax0, ay0) = (T::load(l.rows[row::AX], i0), T::load(l.rows[row::AY], i0));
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
        RewardAxis::Fixed | RewardAxis::StartHeading => (ax0, ay0),
    };
    let a = issued.clamp_to(T::splat(-1.0), T::splat(1.0));
    let ctrl = a * cfg.ctrl_cost_weight * a;
    let seen = if cfg.backlash > 0.0 {
        s.phi - offset + gap
    } else {
        s.phi - offset
    };
    let vals = obs_values(&terms, s.p, seen, u, uh, &tr, ax, ay);
    let n = T::LANES;
    // A step is committed only if every value it keeps or returns is within float32's
    // range (the observation is float32, and SB3 casts the reward to it): one test of the
    // sum of their magnitudes, which is also false for a NaN or an infinity anywhere.
    // (Plain operators here and below: no std adaptor that might stay a call outside the
    // AVX2 copy of this function; u, sin and cos are bounded when their inputs are finite.)
    let total = forward.abs()
        + ctrl.abs()
        + s.p.abs()
        + s.phi.abs()
        + s.psi.abs()
        + s.x.abs()
        + s.y.abs()
        + ax.abs()
        + ay.abs()
        + tr.sphi.abs()
        + tr.cphi.abs()
        + tr.spsi.abs()
        + tr.cpsi.abs()
        + vals[2].abs()
        + vals[3].abs()
        + gap.abs()
        + uh.abs();
    let all_finite = (T::splat(F32_MAX) - total).all_ge(0.0);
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
        let r = &mut l.rows;
        s.p.store(r[row::P], i0);
        s.phi.store(r[row::PHI], i0);
        u.store(r[row::U], i0);
        s.psi.store(r[row::PSI], i0);
        s.x.store(r[row::X], i0);
        s.y.store(r[row::Y], i0);
        ax.store(r[row::AX], i0);
        ay.store(r[row::AY], i0);
        tr.sphi.store(r[row::SPHI], i0);
        tr.cphi.store(r[row::CPHI], i0);
        tr.spsi.store(r[row::SPSI], i0);
        tr.cpsi.store(r[row::CPSI], i0);
        if cfg.backlash > 0.0 {
            gap.store(r[row::GAP], i0);
            uh.store(r[row::UH], i0);
        }
        (forward - ctrl).store(o.reward, i0);
        s.x.store(o.info[info::X], i0);
        s.y.store(o.info[info::Y], i0);
        forward.store(o.info[info::FORWARD], i0);
        (T::splat(0.0) - ctrl).store(o.info[info::REWARD_CTRL], i0);
        T::splat(0.0).store(o.info[info::FAILURE], i0);
        if cfg.measures_bound() {
            T::load(l.rows[row::BOUND], i0).store(o.info[info::BOUND], i0);
        } else {
            T::splat(f64::NAN).store(o.info[info::BOUND], i0);
        }
        if ctx.score_from.is_none() {
            T::splat(f64::NAN).store(o.info[info::SCORE], i0);
        }
        // with a goal (only): where P started the step, and the control costs, per lane
        let goal = cfg
            .has_goal()
            .then(|| (start.x.to_array(), start.y.to_array(), ctrl.to_array()));
        #[allow(clippy::needless_range_loop)]
        for j in 0..n {
            let i = i0 + j;
            l.steps[i] += 1;
            if ctx.score_from.is_some() {
                o.info[info::SCORE][i] = score_step(ctx, l, i);
            }
            let od = ctx.obs_dim;
            let mut row = [
                obs[0][j], obs[1][j], obs[2][j], obs[3][j], obs[4][j], obs[5][j],
            ];
            if cfg.obs_noise > 0.0 {
                row = noisy(ctx, row, draw_noise(ctx, l, i));
            }
            write_obs_row(ctx, row, l.steps[i], &mut o.obs[i * od..(i + 1) * od]);
            let truncated = cfg.max_episode_steps.is_some_and(|m| l.steps[i] >= m);
            let reached = goal.as_ref().is_some_and(|(sx, sy, ctrls)| {
                goal_step(ctx, l, o, i, [sx[j], sy[j]], ctrls[j], false, truncated)
            });
            o.terminated[i] = reached;
            o.truncated[i] = truncated;
            if reached || truncated {
                end_episode(ctx, l, o, i);
            }
        }
        return;
    }
    // the rare case (an env to reset or a non-finite value): one env at a time
    // the state this step ended in, row by row, for the per-env bookkeeping
    let next: [T; row::DIM] = {
        let mut v = [T::splat(0.0); row::DIM];
        v[row::P] = s.p;
        v[row::PHI] = s.phi;
        v[row::U] = u;
        v[row::PSI] = s.psi;
        v[row::X] = s.x;
        v[row::Y] = s.y;
        v[row::AX] = ax;
        v[row::AY] = ay;
        v[row::SPHI] = tr.sphi;
        v[row::CPHI] = tr.cphi;
        v[row::SPSI] = tr.spsi;
        v[row::CPSI] = tr.cpsi;
        if cfg.backlash > 0.0 {
            v[row::GAP] = gap;
            v[row::UH] = uh;
        } else {
            // not stepped without backlash: as they were (the common case leaves them too)
            v[row::GAP] = T::load(l.rows[row::GAP], i0);
            v[row::UH] = T::load(l.rows[row::UH], i0);
        }
        for r in row::EPISODE {
            v[r] = T::load(l.rows[r], i0); // not changed by the numerics
        }
        v
    };
    let next = next.map(T::to_array);
    let (forward, ctrl) = (forward.to_array(), ctrl.to_array());
    for j in 0..n {
        let end = EnvEnd {
            values: next.map(|r| r[j]),
            forward: forward[j],
            ctrl: ctrl[j],
            obs: obs.map(|c| c[j]),
        };
        finish_env(ctx, l, o, i0 + j, &end);
    }
}

/// What ends an episode: per the autoreset mode, mark the env for a reset at the next step
/// or reset it now (keeping the last observation in `final_obs`).
#[inline(always)]
fn end_episode(ctx: &Ctx, l: &mut EnvRange<'_>, o: &mut Outs<'_>, i: usize) {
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

/// The largest magnitude a value of a committed step may have: float32's largest.
pub(super) const F32_MAX: f64 = f32::MAX as f64;

/// Whether the values' magnitudes add up to at most [`F32_MAX`] (false if one is NaN or
/// infinite): the test a step's state and outputs pass before they are committed.
pub(super) fn in_f32_range(values: impl Iterator<Item = f64>) -> bool {
    values.map(f64::abs).sum::<f64>() <= F32_MAX
}

/// Whether env i's state and its observation are within float32's range.
pub(super) fn state_in_f32_range(ctx: &Ctx, l: &EnvRange<'_>, i: usize) -> bool {
    let mut obs = [0f32; OBS_BASE + 2];
    write_obs(ctx, l, i, &mut obs[..ctx.obs_dim]);
    in_f32_range(l.values_at(i).into_iter()) && obs.iter().all(|v| v.is_finite())
}

/// One env's state at the end of a step, before it is committed.
struct EnvEnd {
    /// The state rows.
    values: [f64; row::DIM],
    forward: f64,
    ctrl: f64,
    obs: [f64; 6],
}

#[inline(always)]
fn finish_env(ctx: &Ctx, l: &mut EnvRange<'_>, o: &mut Outs<'_>, i: usize, e: &EnvEnd) {
    let cfg = &ctx.cfg;
    let od = ctx.obs_dim;
    let obs = &mut o.obs[i * od..(i + 1) * od];
    if l.needs_reset[i] {
        // this env's numbers are discarded: the step after an episode's end resets it
        reset_env(ctx, l, i);
        write_obs(ctx, l, i, obs);
        write_info(&mut o.info, i, reset_info(ctx, l, i));
        write_goal_reset_info(ctx, l, &mut o.info, i);
        o.reward[i] = 0.0;
        o.terminated[i] = false;
        o.truncated[i] = false;
        return;
    }
    let before = [l.rows[row::X][i], l.rows[row::Y][i]]; // (a goal's progress is from here)
    let finite = in_f32_range(
        e.values
            .iter()
            .chain(&e.obs)
            .chain(&[e.forward, e.ctrl])
            .copied(),
    );
    l.steps[i] += 1;
    let (reward, terminated, failure) = if finite {
        l.set_values(i, e.values);
        let mut row = e.obs;
        if cfg.obs_noise > 0.0 {
            row = noisy(ctx, row, draw_noise(ctx, l, i));
        }
        write_obs_row(ctx, row, l.steps[i], obs);
        (e.forward - e.ctrl, false, false)
    } else {
        // Never continue from a non-finite state: keep the last finite one, end the episode.
        write_obs(ctx, l, i, obs);
        (0.0, true, true)
    };
    let truncated = cfg.max_episode_steps.is_some_and(|m| l.steps[i] >= m);
    let forward = if failure { 0.0 } else { e.forward };
    let failure = if failure { 1.0 } else { 0.0 };
    let score = if finite {
        score_step(ctx, l, i)
    } else {
        score_of(ctx, &l.values_at(i), l.steps[i] - 1) // the measurement stops with the state
    };
    let v = l.values_at(i);
    let bound = info_bound(ctx, &v);
    let row = [
        v[row::X],
        v[row::Y],
        forward,
        0.0 - e.ctrl,
        failure,
        bound,
        score,
    ];
    write_info(&mut o.info, i, row);
    o.reward[i] = reward;
    let reached = ctx.cfg.has_goal() && goal_step(ctx, l, o, i, before, e.ctrl, !finite, truncated);
    let terminated = terminated || reached;
    o.terminated[i] = terminated;
    o.truncated[i] = truncated;
    if terminated || truncated {
        end_episode(ctx, l, o, i);
    }
}
