//! The state of a batch and the views the step works on.
//!
//! The floating-point state is one field-major buffer: one row of n values (one per env) per
//! field of [`row`], as the info buffer has. The typed columns (per-env models, step counts,
//! reset flags, random streams) sit beside it. A new state field is one more row in [`row`].

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::dynamics::Model;
use crate::error::{Error, Result};

use super::config::{info, MAX_ACTION_DELAY};

/// The rows of the state buffer (also the order of a snapshot's record).
pub(super) mod row {
    /// Momentum p = v1 - beta(phi) phid.
    pub const P: usize = 0;
    /// Joint angle (rad).
    pub const PHI: usize = 1;
    /// Joint rate held by the drive (rad/s).
    pub const U: usize = 2;
    /// Heading of platform 1 (rad).
    pub const PSI: usize = 3;
    /// Hinge x (m).
    pub const X: usize = 4;
    /// Hinge y (m).
    pub const Y: usize = 5;
    /// Reward axis, x component.
    pub const AX: usize = 6;
    /// Reward axis, y component.
    pub const AY: usize = 7;
    /// sin phi, carried from step to step (set from the library at every reset or state
    /// change, advanced by angle addition in between); the next three rows likewise.
    pub const SPHI: usize = 8;
    /// cos phi.
    pub const CPHI: usize = 9;
    /// sin psi.
    pub const SPSI: usize = 10;
    /// cos psi.
    pub const CPSI: usize = 11;
    /// The vehicle's bound (m/s), where it is measured (0 elsewhere): set at every reset
    /// that draws a vehicle. The next three rows are the score's measurement.
    pub const BOUND: usize = 12;
    /// Hinge x when the scored part of the episode began (m).
    pub const X0: usize = 13;
    /// Hinge y when the scored part began (m).
    pub const Y0: usize = 14;
    /// The score's heading (rad): with `score_axis="mean_heading"` the sum of psi over the
    /// steps since the scored part began (the mean is this over their number), with
    /// `"start_heading"` the heading the episode started with.
    pub const SCORE_PSI: usize = 15;
    /// The hinge's offset (rad): its true angle [`PHI`] minus the drive's angle, which the
    /// drive's limits and the observation use (`phi_offset`, drawn at each reset within
    /// `phi_offset_spread`).
    pub const OFFSET: usize = 16;
    /// The sensor noise in the last observation, one row per measured component (with
    /// `obs_noise`; 0 without): the observation is the state's values plus these.
    pub const NOISE: usize = 17;
    /// With `backlash`, the play's state: the drive's angle less the hinge's (both in the
    /// drive's frame), within +-backlash (0 without).
    pub const GAP: usize = NOISE + super::super::OBS_BASE;
    /// With `backlash`, the hinge's own rate over the last substep (rad/s): the drive's while
    /// it takes the hinge along, 0 while it crosses the play (without backlash it is [`U`]).
    pub const UH: usize = GAP + 1;
    /// With a goal, the goal's x in the world (m), drawn at each reset (0 without); the
    /// next two rows likewise.
    pub const GX: usize = UH + 1;
    /// The goal's y in the world (m).
    pub const GY: usize = GX + 1;
    /// The goal's distance from P at the reset (m): the time score's distance.
    pub const GD0: usize = GY + 1;
    /// Number of rows.
    pub const DIM: usize = GD0 + 1;
    /// An env at rest at the origin, heading and axis along x, without an offset or noise.
    pub const AT_REST: [f64; DIM] = {
        let mut v = [0.0; DIM];
        (v[AX], v[CPHI], v[CPSI]) = (1.0, 1.0, 1.0);
        v
    };
    /// The rows an episode holds apart from the numerics: what its reset drew (the bound,
    /// the offset), the score's measurement and the last observation's noise. A step's
    /// numerics leave them, and setting a state through `EnvState` keeps them.
    pub const EPISODE: [usize; 14] = [
        BOUND,
        X0,
        Y0,
        SCORE_PSI,
        OFFSET,
        NOISE,
        NOISE + 1,
        NOISE + 2,
        NOISE + 3,
        NOISE + 4,
        NOISE + 5,
        GX,
        GY,
        GD0,
    ];
}

/// The state of n envs.
#[derive(Debug, Clone)]
pub(super) struct Columns {
    n: usize,
    /// Distance between the starts of two rows (values): n rounded up to whole cache lines,
    /// an odd number of them, so that the rows start in different L1 cache sets. With rows
    /// exactly n apart, at n = 4096 every row starts at the same address modulo 4 KiB, the
    /// twelve streams of a step compete for one set, and the step runs 7% slower.
    stride: usize,
    /// `row::DIM * stride` values, field-major (row r is `values[r * stride..][..n]`).
    values: Vec<f64>,
    pub models: Vec<Model>,
    pub steps: Vec<u64>,
    pub needs_reset: Vec<bool>,
    pub rngs: Vec<ChaCha8Rng>,
    /// The actions on their way to the drive (`action_delay` per env, env-major): env i's
    /// slot `k % delay` holds the action issued at its step k - delay.
    delay: usize,
    delayed: Vec<f64>,
}

/// A vector of `len` copies of `v` for a batch of `num_envs` envs, or an error naming the
/// batch size if it cannot be allocated (nothing is then allocated).
fn try_filled<T: Clone>(num_envs: usize, len: usize, v: T) -> Result<Vec<T>> {
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|_| Error::TooLarge {
        what: "num_envs",
        count: num_envs,
    })?;
    out.resize(len, v);
    Ok(out)
}

impl Columns {
    /// n envs at rest at the origin, each with `model`, an unseeded stream and `delay` zero
    /// actions on their way to the drive.
    pub fn new(n: usize, model: Model, delay: usize) -> Result<Self> {
        const LINE: usize = 8; // f64 per 64-byte cache line
        let too_large = Error::TooLarge {
            what: "num_envs",
            count: n,
        };
        let lines = n.checked_next_multiple_of(LINE).ok_or(too_large.clone())? / LINE;
        let stride = (lines | 1) * LINE;
        let total = stride.checked_mul(row::DIM).ok_or(too_large)?;
        let mut values = try_filled(n, total, 0.0)?;
        for (r, v) in row::AT_REST.iter().enumerate() {
            values[r * stride..(r + 1) * stride].fill(*v);
        }
        Ok(Self {
            n,
            stride,
            values,
            models: try_filled(n, n, model)?,
            steps: try_filled(n, n, 0)?,
            needs_reset: try_filled(n, n, false)?,
            rngs: try_filled(n, n, ChaCha8Rng::seed_from_u64(0))?,
            delay,
            delayed: try_filled(
                n,
                n.checked_mul(delay).ok_or(Error::TooLarge {
                    what: "num_envs",
                    count: n,
                })?,
                0.0,
            )?,
        })
    }

    /// Every field of env i, in the order of [`row`].
    pub fn values_at(&self, i: usize) -> [f64; row::DIM] {
        std::array::from_fn(|r| self.values[r * self.stride + i])
    }

    /// Env i's actions on their way to the drive, by slot (`d` is the delay).
    pub fn delayed_of(&self, i: usize, d: usize) -> Vec<f64> {
        debug_assert_eq!(d, self.delay);
        self.delayed[i * d..(i + 1) * d].to_vec()
    }

    /// A mutable view of every env.
    pub fn view(&mut self) -> EnvRange<'_> {
        let n = self.n;
        let mut rows = self.values.chunks_exact_mut(self.stride);
        EnvRange {
            rows: std::array::from_fn(|_| rows.next().map_or(&mut [][..], |r| &mut r[..n])),
            models: &mut self.models,
            steps: &mut self.steps,
            needs_reset: &mut self.needs_reset,
            rngs: &mut self.rngs,
            delay: self.delay,
            delayed: &mut self.delayed,
        }
    }
}

/// Mutable views of the state of a range of envs (indices relative to the range).
pub(super) struct EnvRange<'a> {
    pub rows: [&'a mut [f64]; row::DIM],
    pub models: &'a mut [Model],
    pub steps: &'a mut [u64],
    pub needs_reset: &'a mut [bool],
    pub rngs: &'a mut [ChaCha8Rng],
    /// Actions on their way to the drive per env (see [`Columns`]).
    pub delay: usize,
    pub delayed: &'a mut [f64],
}

impl<'a> EnvRange<'a> {
    /// Env i's actions on their way to the drive (empty without a delay).
    #[inline(always)]
    pub fn queue(&mut self, i: usize) -> &mut [f64] {
        &mut self.delayed[i * self.delay..(i + 1) * self.delay]
    }

    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Every field of env i, in the order of [`row`].
    #[inline(always)]
    pub fn values_at(&self, i: usize) -> [f64; row::DIM] {
        std::array::from_fn(|r| self.rows[r][i])
    }

    /// Overwrites every field of env i, in the order of [`row`].
    #[inline(always)]
    pub fn set_values(&mut self, i: usize, values: [f64; row::DIM]) {
        for (r, v) in values.into_iter().enumerate() {
            self.rows[r][i] = v;
        }
    }

    /// A copy of everything env i holds (no heap: for undoing a change to one env).
    pub fn save(&self, i: usize) -> SavedEnv {
        SavedEnv {
            values: self.values_at(i),
            model: self.models[i],
            steps: self.steps[i],
            needs_reset: self.needs_reset[i],
            rng: self.rngs[i].clone(),
            delayed: {
                let mut q = [0.0; MAX_ACTION_DELAY as usize];
                q[..self.delay]
                    .copy_from_slice(&self.delayed[i * self.delay..(i + 1) * self.delay]);
                q
            },
        }
    }

    /// Puts back what [`EnvRange::save`] copied.
    pub fn restore(&mut self, i: usize, s: SavedEnv) {
        self.set_values(i, s.values);
        self.models[i] = s.model;
        self.steps[i] = s.steps;
        self.needs_reset[i] = s.needs_reset;
        self.rngs[i] = s.rng;
        let d = self.delay;
        self.queue(i).copy_from_slice(&s.delayed[..d]);
    }

    /// The carried [sin phi, cos phi, sin psi, cos psi] rows.
    #[inline(always)]
    pub fn trig_rows(&self) -> [&[f64]; 4] {
        [
            &*self.rows[row::SPHI],
            &*self.rows[row::CPHI],
            &*self.rows[row::SPSI],
            &*self.rows[row::CPSI],
        ]
    }

    /// The envs before `mid` and those from `mid` on.
    pub fn split_at(self, mid: usize) -> (EnvRange<'a>, EnvRange<'a>) {
        let (first, second) = split_rows(self.rows, mid);
        let (m1, m2) = self.models.split_at_mut(mid);
        let (s1, s2) = self.steps.split_at_mut(mid);
        let (n1, n2) = self.needs_reset.split_at_mut(mid);
        let (g1, g2) = self.rngs.split_at_mut(mid);
        let (q1, q2) = self.delayed.split_at_mut(mid * self.delay);
        (
            EnvRange {
                rows: first,
                models: m1,
                steps: s1,
                needs_reset: n1,
                rngs: g1,
                delay: self.delay,
                delayed: q1,
            },
            EnvRange {
                rows: second,
                models: m2,
                steps: s2,
                needs_reset: n2,
                rngs: g2,
                delay: self.delay,
                delayed: q2,
            },
        )
    }
}

/// Everything one env holds, copied.
pub(super) struct SavedEnv {
    values: [f64; row::DIM],
    model: Model,
    steps: u64,
    needs_reset: bool,
    rng: ChaCha8Rng,
    delayed: [f64; MAX_ACTION_DELAY as usize],
}

/// Output views of a range of envs.
pub(super) struct Outs<'a> {
    pub obs: &'a mut [f32],
    pub reward: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
    pub info: InfoRows<'a>,
    pub final_obs: Option<&'a mut [f32]>,
}

/// The info buffer's rows, one per field: [`info::ALL`] of them, those past the buffer's
/// end (the goal's, in a buffer of [`info::DIM`] rows) empty.
pub(super) type InfoRows<'a> = [&'a mut [f64]; info::ALL];

/// A field-major info buffer of `info::DIM * n` or `info::ALL * n` values as its rows
/// (n >= 1).
pub(super) fn info_rows(info: &mut [f64], n: usize) -> InfoRows<'_> {
    let mut rows = info.chunks_exact_mut(n);
    std::array::from_fn(|_| rows.next().unwrap_or_default())
}

/// Writes env i's values of the info fields every env has (the first [`info::DIM`]).
#[inline(always)]
pub(super) fn write_info(rows: &mut InfoRows<'_>, i: usize, values: [f64; info::DIM]) {
    for (row, v) in rows.iter_mut().zip(values) {
        row[i] = v;
    }
}

/// Splits field-major rows at `mid`: the first halves and the second halves, each in order
/// (an empty row, an info field the buffer does not have, into two empty ones).
fn split_rows<'a, const K: usize>(
    rows: [&'a mut [f64]; K],
    mid: usize,
) -> ([&'a mut [f64]; K], [&'a mut [f64]; K]) {
    let mut second: [&'a mut [f64]; K] = std::array::from_fn(|_| Default::default());
    let mut k = 0;
    let first = rows.map(|r| {
        let (a, b) = if r.is_empty() {
            (r, Default::default())
        } else {
            r.split_at_mut(mid)
        };
        second[k] = b;
        k += 1;
        a
    });
    (first, second)
}

impl<'a> Outs<'a> {
    /// The envs before `mid` and those from `mid` on (`od`: observation length).
    pub fn split_at(self, mid: usize, od: usize) -> (Outs<'a>, Outs<'a>) {
        let (o1, o2) = self.obs.split_at_mut(mid * od);
        let (r1, r2) = self.reward.split_at_mut(mid);
        let (te1, te2) = self.terminated.split_at_mut(mid);
        let (tr1, tr2) = self.truncated.split_at_mut(mid);
        let (i1, i2) = split_rows(self.info, mid);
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
