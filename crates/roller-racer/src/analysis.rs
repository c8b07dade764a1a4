//! The periodic regime of a periodic gait and its drift speed k_x (the paper's Section III,
//! docs/dynamics.md §10), the control family (5) and its optimum under the drive's limits.
//!
//! With phi(t) prescribed, the momentum obeys the linear equation p' = a(t) p + b(t) with
//! T-periodic coefficients. One period of the homogeneous and of the particular solution
//! gives the monodromy: p(T) = b_T + lambda p(0), so the periodic solution starts at
//! p(0) = b_T / (1 - lambda). One more period from there, with psi, x, y and the integral
//! of psi, gives psi* (the mean heading), the displacement of P and k_x (eq. (22)).
//! Both passes use an adaptive Dormand-Prince 5(4) integrator.

use rayon::prelude::*;

use crate::dynamics::Model;
use crate::error::{check, Error, Result};
use crate::params::{Limits, S1_MARGIN};

/// A T-periodic joint motion phi(t) with its rate phid(t).
pub trait Gait: Sync {
    /// The period T (s).
    fn period(&self) -> f64;
    /// (phi, phid) at time t in [0, T].
    fn phi_phid(&self, t: f64) -> (f64, f64);
    /// Times in (0, T) where phi or phid is not smooth; the integrator restarts there.
    fn breakpoints(&self) -> &[f64] {
        &[]
    }
    /// max |phi| over the period (used to check the gait against the S1 singularity).
    fn max_abs_phi(&self) -> f64;
}

/// The paper's family (5):
/// `phi(t) = alpha C_N sum_j (-1)^j binom(N, j) sin^(2j+1)(w t) / (2j+1) + phi0`,
/// with `C_N = prod_{n=1..N} (2n+1)/(2n)`, so that `max |phi - phi0| = alpha`, and
/// `phid = alpha C_N w cos^(2N+1)(w t)`.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyGait {
    /// Amplitude (rad).
    pub alpha: f64,
    /// Sharpness N.
    pub n: u32,
    /// Period T (s).
    pub period: f64,
    /// Offset phi0 (rad).
    pub phi0: f64,
    c_n: f64,
    coefs: Vec<f64>,
}

/// Largest sharpness accepted (C_N and the binomials stay well conditioned far beyond).
pub const MAX_SHARPNESS: u32 = 64;

/// The largest sharpness N that [`optimize_family`] searches unless told otherwise (the
/// optimum of Table II is at N = 2; k_x barely moves past N = 8).
pub const DEFAULT_MAX_SHARPNESS: u32 = 8;

impl FamilyGait {
    /// Validates and builds the gait.
    pub fn new(alpha: f64, n: u32, period: f64, phi0: f64) -> Result<Self> {
        check(
            alpha.is_finite() && alpha >= 0.0,
            "alpha",
            alpha,
            "must be finite and >= 0",
        )?;
        check(
            n <= MAX_SHARPNESS,
            "N",
            n as f64,
            &format!("must be <= {MAX_SHARPNESS}"),
        )?;
        check_period(period)?;
        check(phi0.is_finite(), "phi0", phi0, "must be finite")?;
        let c_n = sharpness_constant(n);
        let mut coefs = Vec::with_capacity(n as usize + 1);
        let mut binom = 1.0;
        for j in 0..=n {
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            coefs.push(sign * binom / (2 * j + 1) as f64);
            binom = binom * (n - j) as f64 / (j + 1) as f64;
        }
        Ok(Self {
            alpha,
            n,
            period,
            phi0,
            c_n,
            coefs,
        })
    }

    /// C_N = prod_{n=1..N} (2n+1)/(2n).
    pub fn c_n(&self) -> f64 {
        self.c_n
    }

    /// Peak rate alpha C_N w.
    pub fn peak_rate(&self) -> f64 {
        self.alpha * self.c_n * std::f64::consts::TAU / self.period
    }

    /// Peak acceleration alpha C_N w^2 (2N+1) max_u cos^(2N)(u) sin(u).
    pub fn peak_accel(&self) -> f64 {
        let w = std::f64::consts::TAU / self.period;
        self.alpha * self.c_n * w * w * (2 * self.n + 1) as f64 * cos_sin_peak(self.n)
    }

    /// phidd at time t (for tests and plots; the analysis itself never needs it).
    pub fn phidd(&self, t: f64) -> f64 {
        let w = std::f64::consts::TAU / self.period;
        let (s, c) = (w * t).sin_cos();
        -self.alpha * self.c_n * w * w * (2 * self.n + 1) as f64 * c.powi(2 * self.n as i32) * s
    }
}

fn check_period(period: f64) -> Result<()> {
    check(
        period.is_finite() && period > 0.0,
        "T",
        period,
        "must be finite and > 0",
    )
}

/// C_N = prod_{n=1..N} (2n+1)/(2n).
pub fn sharpness_constant(n: u32) -> f64 {
    (1..=n)
        .map(|k| (2 * k + 1) as f64 / (2 * k) as f64)
        .product()
}

/// max over u of cos^(2N)(u) sin(u) = (2N/(2N+1))^N / sqrt(2N+1) (at tan^2 u = 1/(2N)).
pub fn cos_sin_peak(n: u32) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let m = 2.0 * n as f64;
    (m / (m + 1.0)).powi(n as i32) / (m + 1.0).sqrt()
}

impl Gait for FamilyGait {
    fn period(&self) -> f64 {
        self.period
    }

    #[inline]
    fn phi_phid(&self, t: f64) -> (f64, f64) {
        let w = std::f64::consts::TAU / self.period;
        let (s, c) = (w * t).sin_cos();
        let s2 = s * s;
        // Horner in s^2: sum_j coef_j s^(2j+1)
        let mut acc = 0.0;
        for &k in self.coefs.iter().rev() {
            acc = acc * s2 + k;
        }
        let phi = self.alpha * self.c_n * acc * s + self.phi0;
        let phid = self.alpha * self.c_n * w * c * c.powi(2 * self.n as i32);
        (phi, phid)
    }

    fn max_abs_phi(&self) -> f64 {
        self.alpha + self.phi0.abs()
    }
}

/// A gait from closures phi(t) and phid(t) on [0, T].
pub struct FnGait<F: Fn(f64) -> (f64, f64) + Sync> {
    period: f64,
    f: F,
    breaks: Vec<f64>,
    max_abs_phi: f64,
}

impl<F: Fn(f64) -> (f64, f64) + Sync> FnGait<F> {
    /// `f(t)` returns (phi, phid); `breaks` are the times in (0, T) where it is not smooth.
    /// max |phi| is estimated from 4096 samples.
    pub fn new(period: f64, f: F, mut breaks: Vec<f64>) -> Result<Self> {
        check_period(period)?;
        breaks.retain(|&b| b > 0.0 && b < period);
        breaks.sort_by(f64::total_cmp);
        let max_abs_phi = (0..4096)
            .map(|k| f(period * k as f64 / 4096.0).0.abs())
            .fold(0.0, f64::max);
        Ok(Self {
            period,
            f,
            breaks,
            max_abs_phi,
        })
    }
}

impl<F: Fn(f64) -> (f64, f64) + Sync> Gait for FnGait<F> {
    fn period(&self) -> f64 {
        self.period
    }
    fn phi_phid(&self, t: f64) -> (f64, f64) {
        (self.f)(t)
    }
    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }
    fn max_abs_phi(&self) -> f64 {
        self.max_abs_phi
    }
}

/// A periodic gait given as samples of phi and phid at times 0 <= t_0 < ... < t_{k-1} < T,
/// interpolated by cubic Hermite pieces (phi from the values and rates at both ends, phid
/// as the piece's derivative) and wrapped around the period.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledGait {
    period: f64,
    t: Vec<f64>,
    phi: Vec<f64>,
    phid: Vec<f64>,
    breaks: Vec<f64>,
    max_abs_phi: f64,
}

impl SampledGait {
    /// Validates the samples (same lengths, at least 2, finite, strictly increasing in [0, T)).
    pub fn new(period: f64, t: Vec<f64>, phi: Vec<f64>, phid: Vec<f64>) -> Result<Self> {
        check_period(period)?;
        if t.len() != phi.len() || t.len() != phid.len() {
            return Err(Error::ShapeMismatch {
                what: "gait samples",
                got: phi.len().min(phid.len()),
                expected: t.len(),
            });
        }
        check(
            t.len() >= 2,
            "gait samples",
            t.len() as f64,
            "need at least 2 samples",
        )?;
        for (name, v) in [("t", &t), ("phi", &phi), ("phid", &phid)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(Error::InvalidParameter {
                    field: name,
                    value: *x,
                    requirement: "samples must be finite".into(),
                });
            }
        }
        check(
            t[0] >= 0.0 && t[t.len() - 1] < period,
            "t",
            t[0],
            "sample times must lie in [0, T)",
        )?;
        if let Some(w) = t.windows(2).find(|w| w[1] <= w[0]) {
            return Err(Error::InvalidParameter {
                field: "t",
                value: w[1],
                requirement: "sample times must increase strictly".into(),
            });
        }
        let breaks = t.iter().copied().filter(|&x| x > 0.0).collect();
        // Hermite pieces overshoot the samples by at most |phid| dt / 4 or so; bound generously.
        let max_abs_phi = (0..t.len())
            .map(|i| {
                let j = (i + 1) % t.len();
                let dt = if j == 0 {
                    period - t[i] + t[0]
                } else {
                    t[j] - t[i]
                };
                phi[i].abs().max(phi[j].abs()) + 0.25 * dt * (phid[i].abs() + phid[j].abs())
            })
            .fold(0.0, f64::max);
        Ok(Self {
            period,
            t,
            phi,
            phid,
            breaks,
            max_abs_phi,
        })
    }
}

impl Gait for SampledGait {
    fn period(&self) -> f64 {
        self.period
    }

    fn phi_phid(&self, t: f64) -> (f64, f64) {
        let k = self.t.len();
        let tt = t.rem_euclid(self.period);
        // the piece [t_i, t_{i+1}) containing tt, wrapping from the last sample to t_0 + T
        let i = match self.t.partition_point(|&x| x <= tt) {
            0 => k - 1,
            p => p - 1,
        };
        let j = (i + 1) % k;
        let t0 = self.t[i];
        let mut t1 = self.t[j];
        let mut x = tt;
        if j <= i {
            t1 += self.period;
            if x < t0 {
                x += self.period;
            }
        }
        let h = t1 - t0;
        let s = (x - t0) / h;
        let (p0, p1, m0, m1) = (self.phi[i], self.phi[j], self.phid[i] * h, self.phid[j] * h);
        let s2 = s * s;
        let s3 = s2 * s;
        let phi = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
            + (s3 - 2.0 * s2 + s) * m0
            + (-2.0 * s3 + 3.0 * s2) * p1
            + (s3 - s2) * m1;
        let dphi = ((6.0 * s2 - 6.0 * s) * p0
            + (3.0 * s2 - 4.0 * s + 1.0) * m0
            + (-6.0 * s2 + 6.0 * s) * p1
            + (3.0 * s2 - 2.0 * s) * m1)
            / h;
        (phi, dphi)
    }

    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }

    fn max_abs_phi(&self) -> f64 {
        self.max_abs_phi
    }
}

/// Error control of the adaptive integrator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// Relative tolerance per step.
    pub rtol: f64,
    /// Absolute tolerance per step.
    pub atol: f64,
}

impl Tolerance {
    /// A tolerance with both parts finite and > 0.
    pub fn new(rtol: f64, atol: f64) -> Result<Self> {
        check(
            rtol.is_finite() && rtol > 0.0,
            "rtol",
            rtol,
            "must be finite and > 0",
        )?;
        check(
            atol.is_finite() && atol > 0.0,
            "atol",
            atol,
            "must be finite and > 0",
        )?;
        Ok(Self { rtol, atol })
    }
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-12,
        }
    }
}

/// The periodic regime of a gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicRegime {
    /// Momentum p at t = 0 on the periodic solution.
    pub p0: f64,
    /// v1 at t = 0 on the periodic solution (the paper's Q(0)).
    pub v1_0: f64,
    /// Monodromy factor: a perturbation of p decays by lambda per period (the paper's 1/P(T)).
    pub lambda: f64,
    /// Mean heading over the period with psi(0) = 0 (rad).
    pub psi_star: f64,
    /// Drift speed k_x: displacement of P over one period along psi*, over T (m/s).
    pub kx: f64,
    /// Displacement of P over one period, x (m), with psi(0) = 0.
    pub dx: f64,
    /// Displacement of P over one period, y (m).
    pub dy: f64,
    /// Heading turned per period psi(T) - psi(0) (rad); 0 for phi0 = 0.
    pub heading_turn: f64,
    /// Radius of the circle P drifts on (m); infinite when the heading does not turn.
    pub radius: f64,
    /// Steps the integrator took over both passes.
    pub steps: usize,
}

fn check_gait(model: &Model, gait: &dyn Gait) -> Result<()> {
    let p = &model.params;
    let a = gait.max_abs_phi();
    let margin = S1_MARGIN * (p.c1 + p.c2);
    let s1 = if a >= std::f64::consts::PI {
        -1.0
    } else {
        p.c1 * a.cos() + p.c2
    };
    if s1 < margin {
        return Err(Error::InvalidParameter {
            field: "alpha",
            value: a,
            requirement: format!("the gait reaches |phi| = {a:.4}, where S1 = c1 cos(phi) + c2 = {s1:.4} is below {margin:.4}"),
        });
    }
    Ok(())
}

/// The periodic regime and k_x of `gait` (docs/dynamics.md §10).
pub fn periodic_regime(model: &Model, gait: &dyn Gait, tol: Tolerance) -> Result<PeriodicRegime> {
    check_gait(model, gait)?;
    let period = gait.period();
    let c1 = model.c1();
    // Pass 1: particular (p(0) = 0) and homogeneous (p(0) = 1) solutions of the p equation.
    let f1 = |t: f64, y: &[f64; 2]| {
        let (phi, u) = gait.phi_phid(t);
        let tm = model.terms(phi);
        let a = u * tm.a_hat - tm.c; // p' = a p + b
        let b = tm.p_dot(u, 0.0);
        [a * y[0] + b, a * y[1]]
    };
    let (y1, s1) = integrate_piecewise(f1, period, gait.breakpoints(), [0.0, 1.0], tol)?;
    let lambda = y1[1];
    let p0 = y1[0] / (1.0 - lambda);
    // Pass 2: one period of the full system on the periodic solution.
    let f2 = |t: f64, y: &[f64; 5]| {
        let (phi, u) = gait.phi_phid(t);
        let tm = model.terms(phi);
        let v1 = y[0] + tm.beta * u;
        let omega = tm.omega(u, v1);
        let v2 = -c1 * omega;
        let (sp, cp) = y[1].sin_cos();
        [
            tm.p_dot(u, y[0]),
            omega,
            v1 * cp - v2 * sp,
            v1 * sp + v2 * cp,
            y[1],
        ]
    };
    let (y2, s2) = integrate_piecewise(
        f2,
        period,
        gait.breakpoints(),
        [p0, 0.0, 0.0, 0.0, 0.0],
        tol,
    )?;
    let psi_star = y2[4] / period;
    let (dx, dy) = (y2[2], y2[3]);
    let kx = (dx * psi_star.cos() + dy * psi_star.sin()) / period;
    let turn = y2[1];
    let chord = dx.hypot(dy);
    let half = (0.5 * turn).sin().abs();
    let radius = if half > 1e-12 {
        chord / (2.0 * half)
    } else {
        f64::INFINITY
    };
    let (phi_0, u_0) = gait.phi_phid(0.0);
    Ok(PeriodicRegime {
        p0,
        v1_0: p0 + model.beta(phi_0) * u_0,
        lambda,
        psi_star,
        kx,
        dx,
        dy,
        heading_turn: turn,
        radius,
        steps: s1 + s2,
    })
}

/// k_x of the family (5) gait (alpha, N, T) with phi0 = 0.
pub fn family_kx(model: &Model, alpha: f64, n: u32, period: f64) -> Result<f64> {
    let g = FamilyGait::new(alpha, n, period, 0.0)?;
    Ok(periodic_regime(model, &g, Tolerance::default())?.kx)
}

/// k_x at each amplitude, in parallel; the first error is returned.
pub fn family_kx_curve(model: &Model, alphas: &[f64], n: u32, period: f64) -> Result<Vec<f64>> {
    alphas
        .par_iter()
        .map(|&a| family_kx(model, a, n, period))
        .collect()
}

fn integrate_piecewise<const D: usize, F: Fn(f64, &[f64; D]) -> [f64; D]>(
    f: F,
    period: f64,
    breaks: &[f64],
    y0: [f64; D],
    tol: Tolerance,
) -> Result<([f64; D], usize)> {
    let mut y = y0;
    let mut t = 0.0;
    let mut steps = 0;
    for &b in breaks.iter().chain(std::iter::once(&period)) {
        if b > t {
            let (yn, s) = dopri5(&f, t, b, y, tol)?;
            y = yn;
            steps += s;
            t = b;
        }
    }
    Ok((y, steps))
}

/// Dormand-Prince 5(4) from t0 to t1 with step-size control; returns y(t1) and the number
/// of accepted steps.
fn dopri5<const D: usize, F: Fn(f64, &[f64; D]) -> [f64; D]>(
    f: &F,
    t0: f64,
    t1: f64,
    y0: [f64; D],
    tol: Tolerance,
) -> Result<([f64; D], usize)> {
    const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
    const A: [[f64; 6]; 7] = [
        [0.0; 6],
        [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    // error weights: 5th-order solution minus the embedded 4th-order one
    const E: [f64; 7] = [
        71.0 / 57600.0,
        0.0,
        -71.0 / 16695.0,
        71.0 / 1920.0,
        -17253.0 / 339200.0,
        22.0 / 525.0,
        -1.0 / 40.0,
    ];
    let span = t1 - t0;
    let mut t = t0;
    let mut y = y0;
    let mut h = span / 64.0;
    let mut k = [[0.0; D]; 7];
    k[0] = f(t, &y);
    let mut steps = 0;
    let mut attempts = 0;
    while t < t1 {
        attempts += 1;
        if attempts > 1_000_000 {
            return Err(Error::InvalidOption {
                field: "gait",
                message: format!(
                    "the integrator did not converge within 1e6 steps (at t = {t:e} of \
                     [{t0:e}, {t1:e}]): the gait is stiff or singular for its period T and \
                     amplitude"
                ),
            });
        }
        let last = t + h >= t1 - 1e-14 * span.abs();
        if last {
            h = t1 - t;
        }
        for s in 1..7 {
            let mut ys = y;
            for (d, v) in ys.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (j, kj) in k.iter().enumerate().take(s) {
                    acc += A[s][j] * kj[d];
                }
                *v += h * acc;
            }
            k[s] = f(t + C[s] * h, &ys);
        }
        // the 5th-order solution is the last stage's argument (FSAL)
        let mut yn = y;
        for (d, v) in yn.iter_mut().enumerate() {
            let mut acc = 0.0;
            for j in 0..6 {
                acc += A[6][j] * k[j][d];
            }
            *v += h * acc;
        }
        let mut err = 0.0;
        for d in 0..D {
            let mut e = 0.0;
            for j in 0..7 {
                e += E[j] * k[j][d];
            }
            let sc = tol.atol + tol.rtol * y[d].abs().max(yn[d].abs());
            let r = h * e / sc;
            err += r * r;
        }
        let err = (err / D as f64).sqrt();
        if !err.is_finite() {
            h *= 0.25;
            continue;
        }
        if err <= 1.0 {
            t = if last { t1 } else { t + h };
            y = yn;
            k[0] = k[6];
            steps += 1;
        }
        let fac = if err == 0.0 {
            5.0
        } else {
            (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
        };
        h *= fac;
    }
    Ok((y, steps))
}

/// Which limit caps the amplitude of a family (5) gait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// |phi| <= phi_max.
    PhiMax,
    /// peak rate <= phid_max.
    PhidMax,
    /// peak acceleration <= phidd_max.
    PhiddMax,
}

impl Bound {
    /// The limit's field name.
    pub fn name(self) -> &'static str {
        match self {
            Bound::PhiMax => "phi_max",
            Bound::PhidMax => "phid_max",
            Bound::PhiddMax => "phidd_max",
        }
    }
}

/// The largest amplitude of the family (5) gait (N, T, phi0 = 0) within the limits, and the
/// limit that sets it; an error for a period that is not finite and > 0.
pub fn alpha_max(limits: &Limits, n: u32, period: f64) -> Result<(f64, Bound)> {
    check_period(period)?;
    let w = std::f64::consts::TAU / period;
    let c = sharpness_constant(n);
    let candidates = [
        (limits.phi_max, Bound::PhiMax),
        (limits.phid_max / (c * w), Bound::PhidMax),
        (
            limits.phidd_max / (c * w * w * (2 * n + 1) as f64 * cos_sin_peak(n)),
            Bound::PhiddMax,
        ),
    ];
    Ok(candidates
        .into_iter()
        .fold((f64::INFINITY, Bound::PhiMax), |best, c| {
            if c.0 < best.0 {
                c
            } else {
                best
            }
        }))
}

/// The best family (5) gait under the limits.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyOptimum {
    /// Its k_x (m/s).
    pub speed: f64,
    /// Sharpness N.
    pub n: u32,
    /// Amplitude (rad).
    pub alpha: f64,
    /// Period (s).
    pub period: f64,
    /// The limits that bind at the optimum (empty when the optimum is interior).
    pub binding: Vec<&'static str>,
}

const GOLDEN: f64 = 0.618_033_988_749_894_8;

/// Maximises a unimodal-looking function on [lo, hi]: a scan of `scan` points, then golden
/// section on the bracket around the best one. Returns (argmax, max).
pub(crate) fn maximise<F: Fn(f64) -> Result<f64>>(
    f: F,
    lo: f64,
    hi: f64,
    scan: usize,
    xtol: f64,
) -> Result<(f64, f64)> {
    let xs: Vec<f64> = (0..=scan)
        .map(|i| lo + (hi - lo) * i as f64 / scan as f64)
        .collect();
    let mut best = (xs[0], f(xs[0])?);
    let mut ib = 0;
    for (i, &x) in xs.iter().enumerate().skip(1) {
        let v = f(x)?;
        if v > best.1 {
            best = (x, v);
            ib = i;
        }
    }
    let (mut a, mut b) = (xs[ib.saturating_sub(1)], xs[(ib + 1).min(scan)]);
    let mut x1 = b - GOLDEN * (b - a);
    let mut x2 = a + GOLDEN * (b - a);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    while b - a > xtol {
        if f1 < f2 {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + GOLDEN * (b - a);
            f2 = f(x2)?;
        } else {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - GOLDEN * (b - a);
            f1 = f(x1)?;
        }
    }
    for (x, v) in [(x1, f1), (x2, f2)] {
        if v > best.1 {
            best = (x, v);
        }
    }
    Ok(best)
}

/// Smallest and largest period searched when T is free (s).
pub const FREE_PERIOD_RANGE: (f64, f64) = (0.1, 8.0);

/// The largest k_x of the family (5) (phi0 = 0) over N in 0..=n_max, alpha within the limits
/// and T (fixed when `period` is given, else free in [`FREE_PERIOD_RANGE`]).
pub fn optimize_family(
    model: &Model,
    limits: &Limits,
    period: Option<f64>,
    n_max: u32,
) -> Result<FamilyOptimum> {
    limits.validate(&model.params)?;
    check(
        n_max <= MAX_SHARPNESS,
        "N_max",
        n_max as f64,
        &format!("must be <= {MAX_SHARPNESS}"),
    )?;
    if let Some(t) = period {
        check_period(t)?;
    }
    let best_alpha = |n: u32, t: f64| -> Result<(f64, f64)> {
        let (amax, _) = alpha_max(limits, n, t)?;
        maximise(
            |a| family_kx(model, a, n, t),
            0.0,
            amax,
            16,
            1e-7 * amax.max(1e-3),
        )
    };
    let per_n: Vec<Result<(u32, f64, f64, f64)>> = (0..=n_max)
        .into_par_iter()
        .map(|n| match period {
            Some(t) => best_alpha(n, t).map(|(a, v)| (n, a, t, v)),
            None => {
                let (lo, hi) = (FREE_PERIOD_RANGE.0.ln(), FREE_PERIOD_RANGE.1.ln());
                let (lt, v) =
                    maximise(|lt| best_alpha(n, lt.exp()).map(|r| r.1), lo, hi, 24, 1e-6)?;
                let t = lt.exp();
                let (a, _) = best_alpha(n, t)?;
                Ok((n, a, t, v))
            }
        })
        .collect();
    let mut best: Option<(u32, f64, f64, f64)> = None;
    for r in per_n {
        let r = r?;
        if best.is_none_or(|b| r.3 > b.3) {
            best = Some(r);
        }
    }
    let (n, alpha, t, speed) = best.expect("at least N = 0 is searched");
    let g = FamilyGait::new(alpha, n, t, 0.0)?;
    let rel = 1e-5;
    let mut binding = vec![];
    if alpha >= limits.phi_max * (1.0 - rel) {
        binding.push(Bound::PhiMax.name());
    }
    if g.peak_rate() >= limits.phid_max * (1.0 - rel) {
        binding.push(Bound::PhidMax.name());
    }
    if g.peak_accel() >= limits.phidd_max * (1.0 - rel) {
        binding.push(Bound::PhiddMax.name());
    }
    Ok(FamilyOptimum {
        speed,
        n,
        alpha,
        period: t,
        binding,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Dynamics, Params};

    #[test]
    fn family_gait_peaks_match_their_closed_forms() {
        for n in 0..8 {
            let g = FamilyGait::new(0.7, n, 1.3, 0.0).unwrap();
            let k = 200_000;
            let (mut phi, mut rate, mut acc) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..k {
                let t = 1.3 * i as f64 / k as f64;
                let (p, u) = g.phi_phid(t);
                phi = phi.max(p.abs());
                rate = rate.max(u.abs());
                acc = acc.max(g.phidd(t).abs());
            }
            assert!((phi - 0.7).abs() < 1e-9, "N {n}: max phi {phi}");
            assert!((rate - g.peak_rate()).abs() < 1e-9 * rate);
            assert!(
                (acc - g.peak_accel()).abs() < 1e-6 * acc,
                "N {n}: {acc} vs {}",
                g.peak_accel()
            );
        }
    }

    #[test]
    fn phid_is_the_derivative_of_phi() {
        let g = FamilyGait::new(0.5, 3, 0.9, 0.1).unwrap();
        for i in 0..50 {
            let t = 0.9 * i as f64 / 50.0;
            let h = 1e-6;
            let fd = (g.phi_phid(t + h).0 - g.phi_phid(t - h).0) / (2.0 * h);
            assert!((fd - g.phi_phid(t).1).abs() < 1e-6);
        }
    }

    #[test]
    fn sampled_gait_reproduces_a_smooth_gait() {
        let g = FamilyGait::new(0.6, 1, 1.0, 0.0).unwrap();
        let k = 400;
        let t: Vec<f64> = (0..k).map(|i| i as f64 / k as f64).collect();
        let (phi, phid): (Vec<f64>, Vec<f64>) = t.iter().map(|&x| g.phi_phid(x)).unzip();
        let s = SampledGait::new(1.0, t, phi, phid).unwrap();
        let m = Model::new(&Params::default(), Dynamics::Derived).unwrap();
        let a = periodic_regime(&m, &g, Tolerance::default()).unwrap().kx;
        let b = periodic_regime(&m, &s, Tolerance::default()).unwrap().kx;
        assert!((a - b).abs() < 1e-6 * a.abs(), "{a} vs {b}");
    }
}
