//! The stroke gait: the joint swings from -A to +A and back as fast as the drive allows,
//! and the best such gait under the limits — the closed form of the optimal-control bound.
//!
//! Each half-period is one stroke over 2A from rest to rest: the rate rises at the full
//! acceleration `accel` up to its cruise value `rate` (or to the peak sqrt(2A accel) when the
//! stroke is too short to reach it), holds, and falls at `accel` to rest at the far end.
//! phidd is bang-off-bang, phid a trapezoid (or triangle), phi piecewise quadratic.
//!
//! Direct collocation of the periodic optimal-control problem (the Python package's
//! `roller_racer.optimal`, CasADi and IPOPT) finds exactly this shape at the default limits:
//! the full stroke A = phi_max at the rate and acceleration limits. [`optimal_stroke`]
//! searches A and the cruise rate, so it is the bound at a fraction of a second per vehicle
//! wherever the collocation optimum has this shape; the tests of the Python package check
//! the two against each other, and the collocation is the reference where they differ.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use crate::analysis::{maximise, periodic_regime, Gait, PeriodicRegime, Tolerance};
use crate::dynamics::Model;
use crate::error::{check, Result};
use crate::params::Limits;

/// A symmetric rest-to-rest stroke gait (see the module docs). t = 0 is at phi = -A, at rest.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeGait {
    amplitude: f64,
    accel: f64,
    peak: f64,
    t_acc: f64,
    t_cruise: f64,
    t_stroke: f64,
    breaks: Vec<f64>,
}

/// The most intervals [`StrokeGait::samples`] meshes a period with (10^7: 320 MB of samples).
pub const MAX_SAMPLE_INTERVALS: usize = 10_000_000;

/// Samples of a gait at the nodes of a mesh: (t, phi, phid, phidd).
pub type StrokeSamples = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

impl StrokeGait {
    /// The stroke over [-amplitude, amplitude] with cruise rate `rate` and acceleration
    /// `accel` (all > 0 and finite). The rate reached is min(rate, sqrt(2 amplitude accel)).
    pub fn new(amplitude: f64, rate: f64, accel: f64) -> Result<Self> {
        for (name, v) in [("amplitude", amplitude), ("rate", rate), ("accel", accel)] {
            check(v.is_finite() && v > 0.0, name, v, "must be finite and > 0")?;
        }
        let dist = 2.0 * amplitude;
        let peak = rate.min((dist * accel).sqrt());
        let t_acc = peak / accel;
        let t_cruise = ((dist - peak * t_acc) / peak).max(0.0);
        let t_stroke = 2.0 * t_acc + t_cruise;
        let mut breaks: Vec<f64> = [t_acc, t_acc + t_cruise, t_stroke]
            .iter()
            .flat_map(|&b| [b, b + t_stroke])
            .filter(|&b| b > 0.0 && b < 2.0 * t_stroke)
            .collect();
        breaks.sort_by(f64::total_cmp);
        breaks.dedup_by(|a, b| (*a - *b).abs() <= 1e-15 * t_stroke);
        Ok(Self {
            amplitude,
            accel,
            peak,
            t_acc,
            t_cruise,
            t_stroke,
            breaks,
        })
    }

    /// The peak rate reached (rad/s).
    pub fn peak_rate(&self) -> f64 {
        self.peak
    }

    /// The stroke's amplitude A (rad).
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Time at the cruise rate per stroke (s); 0 for a triangular rate profile.
    pub fn cruise_time(&self) -> f64 {
        self.t_cruise
    }

    /// Distance from rest and rate, `tau` seconds into a stroke.
    fn stroke(&self, tau: f64) -> (f64, f64) {
        let (a, t1, t2) = (self.accel, self.t_acc, self.t_acc + self.t_cruise);
        if tau < t1 {
            (0.5 * a * tau * tau, a * tau)
        } else if tau < t2 {
            (0.5 * self.peak * t1 + self.peak * (tau - t1), self.peak)
        } else {
            let r = (self.t_stroke - tau).max(0.0);
            (2.0 * self.amplitude - 0.5 * a * r * r, a * r)
        }
    }

    /// phidd at time t: +-accel or 0 (the value on the right of a switch).
    pub fn phidd(&self, t: f64) -> f64 {
        let tt = t.rem_euclid(self.period());
        let (sign, tau) = if tt < self.t_stroke {
            (1.0, tt)
        } else {
            (-1.0, tt - self.t_stroke)
        };
        if tau < self.t_acc {
            sign * self.accel
        } else if tau < self.t_acc + self.t_cruise {
            0.0
        } else {
            -sign * self.accel
        }
    }

    /// One period on a uniform mesh of `intervals` intervals (1 to [`MAX_SAMPLE_INTERVALS`]):
    /// (t, phi, phid, phidd) at the intervals + 1 nodes (t[0] = 0, t[-1] = T).
    pub fn samples(&self, intervals: usize) -> Result<StrokeSamples> {
        check(
            (1..=MAX_SAMPLE_INTERVALS).contains(&intervals),
            "intervals",
            intervals as f64,
            &format!("must be an integer in [1, {MAX_SAMPLE_INTERVALS}]"),
        )?;
        let period = self.period();
        let t: Vec<f64> = (0..=intervals)
            .map(|i| period * i as f64 / intervals as f64)
            .collect();
        let (phi, phid) = t.iter().map(|&x| self.phi_phid(x)).unzip();
        let phidd = t.iter().map(|&x| self.phidd(x)).collect();
        Ok((t, phi, phid, phidd))
    }

    /// The mean of phid^2 over the period ((rad/s)^2), in closed form.
    pub fn mean_rate_squared(&self) -> f64 {
        let ramps = 2.0 * self.accel * self.accel * self.t_acc.powi(3) / 3.0;
        (ramps + self.peak * self.peak * self.t_cruise) / self.t_stroke
    }
}

impl Gait for StrokeGait {
    fn period(&self) -> f64 {
        2.0 * self.t_stroke
    }

    fn phi_phid(&self, t: f64) -> (f64, f64) {
        let tt = t.rem_euclid(self.period());
        if tt < self.t_stroke {
            let (s, u) = self.stroke(tt);
            (-self.amplitude + s, u)
        } else {
            let (s, u) = self.stroke(tt - self.t_stroke);
            (self.amplitude - s, -u)
        }
    }

    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }

    fn max_abs_phi(&self) -> f64 {
        self.amplitude
    }
}

/// The best stroke gait under the limits.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeOptimum {
    /// Its drift speed k_x (m/s).
    pub speed: f64,
    /// speed - ctrl_cost_weight * mean((phid / phid_max)^2): the env's mean reward per step
    /// on this gait (m/s), the objective searched.
    pub reward_rate: f64,
    /// mean((phid / phid_max)^2), the env's control cost per unit weight.
    pub ctrl_cost: f64,
    /// The stroke's amplitude A (rad).
    pub amplitude: f64,
    /// The peak (cruise) rate (rad/s).
    pub rate: f64,
    /// The acceleration (rad/s^2): phidd_max.
    pub accel: f64,
    /// The period, two strokes (s).
    pub period: f64,
    /// The periodic regime of the gait.
    pub regime: PeriodicRegime,
    /// The limits that bind (phidd_max always: the stroke accelerates at the limit).
    pub binding: Vec<&'static str>,
}

/// The smallest amplitude and cruise rate searched, as fractions of their limits: slower or
/// smaller strokes move the vehicle by orders of magnitude less.
const LOW: f64 = 0.02;

/// What a search's optimum depends on, to the bit: the vehicle's parameters and the
/// equation's variant (the model is derived from them), the limits and the control cost's
/// weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Key {
    params: [u64; 12],
    dynamics: u8,
    limits: [u64; 3],
    weight: u64,
}

impl Key {
    fn new(model: &Model, limits: &Limits, weight: f64) -> Self {
        Self {
            params: model.params.to_array().map(f64::to_bits),
            dynamics: model.dynamics as u8,
            limits: limits.to_array().map(f64::to_bits),
            weight: weight.to_bits(),
        }
    }
}

/// The most optima a [`Memo`] keeps (about 200 bytes each); a full one is emptied.
const MEMO_CAP: usize = 1 << 14;

/// The optima this process has searched, by [`Key`]: a vehicle's bound is searched once
/// however many envs are built or reset on it (the scored envs search it at every
/// construction and every reset of a randomised vehicle: 0.2-0.5 s each). The search is
/// deterministic, so a kept optimum is the one the search gives, to the bit, on any thread.
/// Errors are not kept.
struct Memo<T>(OnceLock<Mutex<HashMap<Key, T>>>);

impl<T: Clone> Memo<T> {
    const fn new() -> Self {
        Self(OnceLock::new())
    }

    fn get_or(&self, key: Key, search: impl FnOnce() -> Result<T>) -> Result<T> {
        let map = self.0.get_or_init(|| Mutex::new(HashMap::new()));
        // (a thread that panicked while holding the lock left the map whole: it only
        // inserts or clears)
        let kept = map
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&key)
            .cloned();
        if let Some(v) = kept {
            return Ok(v);
        }
        let v = search()?; // outside the lock: other threads search other vehicles meanwhile
        let mut m = map.lock().unwrap_or_else(|e| e.into_inner());
        if m.len() >= MEMO_CAP {
            m.clear();
        }
        m.insert(key, v.clone());
        Ok(v)
    }
}

static STROKES: Memo<StrokeOptimum> = Memo::new();
static WAISTED: Memo<WaistedOptimum> = Memo::new();

/// The stroke gait (amplitude in [LOW phi_max, phi_max], cruise rate in [LOW top, top], top =
/// min(phid_max, sqrt(2 A phidd_max)), acceleration phidd_max) with the largest `k_x -
/// ctrl_cost_weight * mean((phid / phid_max)^2)`; searched once per vehicle, limits and
/// weight in a process ([`Memo`]).
pub fn optimal_stroke(
    model: &Model,
    limits: &Limits,
    ctrl_cost_weight: f64,
) -> Result<StrokeOptimum> {
    STROKES.get_or(Key::new(model, limits, ctrl_cost_weight), || {
        search_stroke(model, limits, ctrl_cost_weight)
    })
}

fn search_stroke(model: &Model, limits: &Limits, ctrl_cost_weight: f64) -> Result<StrokeOptimum> {
    limits.validate(&model.params)?;
    check(
        ctrl_cost_weight.is_finite() && ctrl_cost_weight >= 0.0,
        "ctrl_cost_weight",
        ctrl_cost_weight,
        "must be finite and >= 0",
    )?;
    let (amax, umax, acc) = (limits.phi_max, limits.phid_max, limits.phidd_max);
    let objective = |g: &StrokeGait| -> Result<f64> {
        let kx = periodic_regime(model, g, Tolerance::default())?.kx;
        Ok(kx - ctrl_cost_weight * g.mean_rate_squared() / (umax * umax))
    };
    // the cruise rate only matters below the peak the amplitude allows
    let best_rate = |a: f64| -> Result<(f64, f64)> {
        let top = umax.min((2.0 * a * acc).sqrt());
        maximise(
            |u| objective(&StrokeGait::new(a, u, acc)?),
            LOW * top,
            top,
            12,
            1e-7 * top,
        )
    };
    let (a, _) = maximise(|a| best_rate(a).map(|r| r.1), LOW * amax, amax, 16, 1e-7)?;
    let (u, _) = best_rate(a)?;
    let g = StrokeGait::new(a, u, acc)?;
    let regime = periodic_regime(model, &g, Tolerance::default())?;
    let ctrl_cost = g.mean_rate_squared() / (umax * umax);
    let rel = 1e-5;
    let mut binding = vec![];
    if a >= amax * (1.0 - rel) {
        binding.push("phi_max");
    }
    if g.peak_rate() >= umax * (1.0 - rel) {
        binding.push("phid_max");
    }
    binding.push("phidd_max");
    Ok(StrokeOptimum {
        speed: regime.kx,
        reward_rate: regime.kx - ctrl_cost_weight * ctrl_cost,
        ctrl_cost,
        amplitude: a,
        rate: g.peak_rate(),
        accel: acc,
        period: g.period(),
        regime,
        binding,
    })
}

/// The stroke with a slow waist (the Python package's `WaistedStrokeGait`, the shape
/// collocation finds on slow vehicles): each stroke over [-A, A] leaves rest at `accel` up to
/// a peak (the highest the outer part allows, sqrt(accel (A - waist) + rate^2 / 2), capped at
/// `top_max`, cruising there if capped), brakes at `accel` to `rate` at phi = -`waist`,
/// crosses |phi| < `waist` at `rate`, and mirrors that to rest at the far end. t = 0 is at
/// phi = -A, at rest, as for [`StrokeGait`]; where the waist is the widest, A - rate^2 /
/// (2 accel), or the peak is no faster than `rate`, it is the stroke of cruise rate `rate`.
#[derive(Debug, Clone, PartialEq)]
pub struct WaistedStrokeGait {
    amplitude: f64,
    accel: f64,
    rate: f64,
    waist: f64,
    top: f64,
    /// the ends of the ramp, the cruise and the brake, from the stroke's start (s)
    t1: f64,
    t2: f64,
    t3: f64,
    t_stroke: f64,
    /// the distance from -A where the cruise, the brake and the waist begin
    d1: f64,
    d2: f64,
    d3: f64,
    /// the plain stroke where the gait is one
    stroke: Option<StrokeGait>,
    breaks: Vec<f64>,
}

impl WaistedStrokeGait {
    /// The waisted stroke over [-amplitude, amplitude]: `rate` across the waist (reachable
    /// from rest within the stroke: rate^2 <= 2 amplitude accel), `waist` in [0, amplitude -
    /// rate^2 / (2 accel)] (a little wider is taken as the widest), the peak at most
    /// `top_max` (the drive's phid_max, >= rate).
    pub fn new(amplitude: f64, rate: f64, waist: f64, accel: f64, top_max: f64) -> Result<Self> {
        for (name, v) in [
            ("amplitude", amplitude),
            ("rate", rate),
            ("accel", accel),
            ("top_max", top_max),
        ] {
            check(v.is_finite() && v > 0.0, name, v, "must be finite and > 0")?;
        }
        check(
            rate * rate <= 2.0 * accel * amplitude * (1.0 + 1e-12),
            "rate",
            rate,
            "must be reachable from rest within the stroke (rate^2 <= 2 accel amplitude)",
        )?;
        check(top_max >= rate, "top_max", top_max, "must be >= rate")?;
        let widest = (amplitude - rate * rate / (2.0 * accel)).max(0.0);
        check(
            waist.is_finite() && waist >= 0.0 && waist <= widest * (1.0 + 1e-12) + 1e-15,
            "waist",
            waist,
            "must be in [0, amplitude - rate^2 / (2 accel)]",
        )?;
        let (a, w, r) = (accel, waist.min(widest), rate);
        let top = (a * (amplitude - w) + 0.5 * r * r).sqrt().min(top_max);
        if w >= widest || top <= r {
            let g = StrokeGait::new(amplitude, r, a)?;
            let t_stroke = 0.5 * g.period();
            let breaks = g.breaks.clone();
            return Ok(Self {
                amplitude,
                accel,
                rate: r,
                waist: w,
                top: g.peak_rate(),
                t1: 0.0,
                t2: 0.0,
                t3: 0.0,
                t_stroke,
                d1: 0.0,
                d2: 0.0,
                d3: 0.0,
                stroke: Some(g),
                breaks,
            });
        }
        let t1 = top / a;
        let d1 = top * top / (2.0 * a);
        let outer = amplitude - w - d1 - (top * top - r * r) / (2.0 * a);
        let tc = outer.max(0.0) / top;
        let t2 = t1 + tc;
        let t3 = t2 + (top - r) / a;
        let d2 = d1 + top * tc;
        let d3 = d2 + (top * top - r * r) / (2.0 * a);
        let t_stroke = 2.0 * (t3 + w / r);
        let mut breaks: Vec<f64> = [t1, t2, t3, t_stroke - t3, t_stroke - t2, t_stroke - t1]
            .iter()
            .flat_map(|&b| [b, b + t_stroke])
            .chain([t_stroke])
            .filter(|&b| b > 0.0 && b < 2.0 * t_stroke)
            .collect();
        breaks.sort_by(f64::total_cmp);
        breaks.dedup_by(|x, y| (*x - *y).abs() <= 1e-15 * t_stroke);
        Ok(Self {
            amplitude,
            accel,
            rate: r,
            waist: w,
            top,
            t1,
            t2,
            t3,
            t_stroke,
            d1,
            d2,
            d3,
            stroke: None,
            breaks,
        })
    }

    /// The widest waist of a stroke of `amplitude` and `rate` at `accel` (its plain stroke).
    pub fn widest(amplitude: f64, rate: f64, accel: f64) -> f64 {
        (amplitude - rate * rate / (2.0 * accel)).max(0.0)
    }

    /// The rate across the waist (rad/s).
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The waist's half-width (rad).
    pub fn waist(&self) -> f64 {
        self.waist
    }

    /// The peak rate of the outer parts (rad/s).
    pub fn peak_rate(&self) -> f64 {
        self.top
    }

    /// Whether the gait is a plain stroke (the widest waist, or a peak no faster than the
    /// waist's rate).
    pub fn is_stroke(&self) -> bool {
        self.stroke.is_some()
    }

    /// Distance from -A and rate in the first half of a stroke, `s` seconds from its start.
    fn half(&self, s: f64) -> (f64, f64) {
        let (a, top, r) = (self.accel, self.top, self.rate);
        if s <= self.t1 {
            (0.5 * a * s * s, a * s)
        } else if s <= self.t2 {
            (self.d1 + top * (s - self.t1), top)
        } else if s <= self.t3 {
            let u = s - self.t2;
            (self.d2 + top * u - 0.5 * a * u * u, top - a * u)
        } else {
            (self.d3 + r * (s - self.t3), r)
        }
    }

    /// Distance from rest and rate, `tau` seconds into a stroke.
    fn stroke_at(&self, tau: f64) -> (f64, f64) {
        if tau <= 0.5 * self.t_stroke {
            self.half(tau)
        } else {
            let (d, u) = self.half((self.t_stroke - tau).max(0.0));
            (2.0 * self.amplitude - d, u)
        }
    }

    /// The mean of phid^2 over the period ((rad/s)^2), in closed form.
    pub fn mean_rate_squared(&self) -> f64 {
        if let Some(g) = &self.stroke {
            return g.mean_rate_squared();
        }
        let (a, top, r) = (self.accel, self.top, self.rate);
        let ramp = a * a * self.t1.powi(3) / 3.0;
        let cruise = top * top * (self.t2 - self.t1);
        let tb = self.t3 - self.t2; // the brake: top - a u, u in [0, tb]
        let brake = (top.powi(3) - (top - a * tb).powi(3)) / (3.0 * a);
        let waist = r * r * (0.5 * self.t_stroke - self.t3);
        (ramp + cruise + brake + waist) / (0.5 * self.t_stroke)
    }
}

impl Gait for WaistedStrokeGait {
    fn period(&self) -> f64 {
        2.0 * self.t_stroke
    }

    fn phi_phid(&self, t: f64) -> (f64, f64) {
        if let Some(g) = &self.stroke {
            return g.phi_phid(t);
        }
        let tt = t.rem_euclid(self.period());
        if tt < self.t_stroke {
            let (s, u) = self.stroke_at(tt);
            (-self.amplitude + s, u)
        } else {
            let (s, u) = self.stroke_at(tt - self.t_stroke);
            (self.amplitude - s, -u)
        }
    }

    fn breakpoints(&self) -> &[f64] {
        &self.breaks
    }

    fn max_abs_phi(&self) -> f64 {
        self.amplitude
    }
}

/// The best waisted stroke under the limits (see [`optimal_waisted_stroke`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WaistedOptimum {
    /// Its drift speed k_x (m/s): at least the best stroke's.
    pub speed: f64,
    /// The amplitude A (rad): the best stroke's.
    pub amplitude: f64,
    /// The rate across the waist (rad/s).
    pub rate: f64,
    /// The waist's half-width (rad); the widest (the plain stroke) where no waist is faster.
    pub waist: f64,
    /// The peak rate of the outer parts (rad/s).
    pub peak: f64,
    /// The period (s).
    pub period: f64,
    /// The best plain stroke, searched first.
    pub stroke: StrokeOptimum,
}

impl WaistedOptimum {
    /// The best stroke itself, as the optimum (no waist is faster): its widest waist.
    fn plain(stroke: StrokeOptimum, accel: f64) -> Self {
        Self {
            speed: stroke.speed,
            amplitude: stroke.amplitude,
            rate: stroke.rate,
            waist: WaistedStrokeGait::widest(stroke.amplitude, stroke.rate, accel),
            peak: stroke.rate,
            period: stroke.period,
            stroke,
        }
    }
}

/// The scans of the waist's rate and width before their golden-section searches (nested:
/// the best width at each rate), and the searches' tolerances (of the rate's range, of the
/// widest waist): the optimum is flat, so its speed is within ~1e-9 of the search's.
const WAIST_RATE_SCAN: usize = 8;
const WAIST_SHARE_SCAN: usize = 5;
const WAIST_XTOL: f64 = 1e-5;

/// The fastest waisted stroke (no control cost): the best stroke ([`optimal_stroke`]) first;
/// where its amplitude is the joint limit, at that amplitude the rate across the waist (in
/// [LOW top, top], top = min(phid_max, sqrt(2 A phidd_max))) and the waist's width as a share
/// of the widest (1: the stroke), with the outer parts at the acceleration limit, capped at
/// phid_max: the best width at each rate, each by a scan and a golden-section search. Its
/// speed is never below the best stroke's (the stroke is a member). On every forward vehicle
/// of `RollerRacerRandom-v0`'s held-out draw it is within 0.2% of collocation over every
/// periodic gait (docs/tasks.md). Searched once per vehicle and limits in a process
/// ([`Memo`]).
pub fn optimal_waisted_stroke(model: &Model, limits: &Limits) -> Result<WaistedOptimum> {
    WAISTED.get_or(Key::new(model, limits, 0.0), || {
        search_waisted(model, limits)
    })
}

fn search_waisted(model: &Model, limits: &Limits) -> Result<WaistedOptimum> {
    let stroke = optimal_stroke(model, limits, 0.0)?;
    let (a, acc, umax) = (stroke.amplitude, limits.phidd_max, limits.phid_max);
    let top = umax.min((2.0 * a * acc).sqrt());
    if a < limits.phi_max * (1.0 - 1e-6) {
        // A stroke short of the joint limit: a waist only takes from the amplitude that the
        // best stroke did not want (collocation agrees with the stroke on every such vehicle
        // it was run on, docs/tasks.md)
        return Ok(WaistedOptimum::plain(stroke, acc));
    }
    let speed = |r: f64, share: f64| -> Result<f64> {
        let w = share * WaistedStrokeGait::widest(a, r, acc);
        let g = WaistedStrokeGait::new(a, r, w, acc, umax)?;
        Ok(periodic_regime(model, &g, Tolerance::default())?.kx)
    };
    let best_share = |r: f64| maximise(|s| speed(r, s), 0.0, 1.0, WAIST_SHARE_SCAN, WAIST_XTOL);
    let (r, _) = maximise(
        |r| best_share(r).map(|b| b.1),
        LOW * top,
        top,
        WAIST_RATE_SCAN,
        WAIST_XTOL * (1.0 - LOW) * top,
    )?;
    let (share, v) = best_share(r)?;
    if v <= stroke.speed {
        return Ok(WaistedOptimum::plain(stroke, acc));
    }
    let g = WaistedStrokeGait::new(
        a,
        r,
        share * WaistedStrokeGait::widest(a, r, acc),
        acc,
        umax,
    )?;
    Ok(WaistedOptimum {
        speed: v,
        amplitude: a,
        rate: r,
        waist: g.waist(),
        peak: g.peak_rate(),
        period: g.period(),
        stroke,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Dynamics, Params};

    #[test]
    fn a_kept_optimum_is_the_searchs_to_the_bit_and_keyed_by_all_it_depends_on() {
        let model = Model::new(&Params::default(), Dynamics::Derived).unwrap();
        let limits = Limits::default();
        let slow = Limits {
            phid_max: 6.0,
            ..Limits::default()
        };
        let printed = Model::new(&Params::default(), Dynamics::Printed).unwrap();
        for _ in 0..2 {
            // the second time from the memo
            for (m, l, w) in [
                (&model, &limits, 0.0),
                (&model, &slow, 0.0),
                (&model, &limits, 0.3),
            ]
            .into_iter()
            .chain([(&printed, &limits, 0.0)])
            {
                let kept = optimal_stroke(m, l, w).unwrap();
                let searched = search_stroke(m, l, w).unwrap();
                assert_eq!(kept.speed.to_bits(), searched.speed.to_bits());
                assert_eq!(kept.amplitude.to_bits(), searched.amplitude.to_bits());
                assert_eq!(kept.rate.to_bits(), searched.rate.to_bits());
                assert_eq!(kept, searched);
            }
            let kept = optimal_waisted_stroke(&model, &slow).unwrap();
            assert_eq!(kept, search_waisted(&model, &slow).unwrap());
        }
        // each key its own optimum: other limits, another weight, the other equation
        let speeds = [
            optimal_stroke(&model, &limits, 0.0).unwrap().reward_rate,
            optimal_stroke(&model, &slow, 0.0).unwrap().reward_rate,
            optimal_stroke(&model, &limits, 0.3).unwrap().reward_rate,
            optimal_stroke(&printed, &limits, 0.0).unwrap().reward_rate,
        ];
        for i in 0..4 {
            for j in 0..i {
                assert_ne!(speeds[i], speeds[j], "{i} {j}");
            }
        }
        // an error is not kept: bad limits stay an error
        let bad = Limits {
            phi_max: -1.0,
            ..Limits::default()
        };
        assert!(optimal_stroke(&model, &bad, 0.0).is_err());
        assert!(optimal_stroke(&model, &bad, 0.0).is_err());
    }

    #[test]
    fn stroke_is_continuous_and_within_its_limits() {
        for (a, u, acc) in [(0.8, 10.0, 120.0), (0.3, 10.0, 120.0), (0.8, 3.0, 50.0)] {
            let g = StrokeGait::new(a, u, acc).unwrap();
            let (t, k) = (g.period(), 100_000);
            let mut prev = g.phi_phid(0.0);
            assert!((prev.0 + a).abs() < 1e-15 && prev.1 == 0.0);
            for i in 1..=k {
                let x = t * i as f64 / k as f64;
                let (p, r) = g.phi_phid(x);
                assert!(p.abs() <= a * (1.0 + 1e-14) && r.abs() <= u * (1.0 + 1e-14));
                // the rate changes by at most accel * dt, the angle by the mean rate * dt
                let dt = t / k as f64;
                assert!((r - prev.1).abs() <= acc * dt * (1.0 + 1e-9) + 1e-12);
                assert!((p - prev.0 - 0.5 * (r + prev.1) * dt).abs() <= acc * dt * dt);
                prev = (p, r);
            }
            let (p_end, r_end) = g.phi_phid(t * (1.0 - 1e-12));
            assert!((p_end + a).abs() < 1e-9 && r_end.abs() < 1e-9);
        }
    }

    #[test]
    fn mean_rate_squared_is_the_integral() {
        let g = StrokeGait::new(0.8, 10.0, 120.0).unwrap();
        let k = 400_000;
        let t = g.period();
        // midpoint rule on a piecewise quadratic integrand
        let s: f64 = (0..k)
            .map(|i| g.phi_phid(t * (i as f64 + 0.5) / k as f64).1.powi(2))
            .sum::<f64>()
            / k as f64;
        assert!((s - g.mean_rate_squared()).abs() < 1e-8 * s, "{s}");
    }

    #[test]
    fn period_is_the_rest_to_rest_time() {
        // full stroke at the default limits: 2 ramps of 1/12 s and 0.7667 rad at 10 rad/s
        let g = StrokeGait::new(0.8, 10.0, 120.0).unwrap();
        let t_stroke = 2.0 / 12.0 + (1.6 - 100.0 / 120.0) / 10.0;
        assert!((g.period() - 2.0 * t_stroke).abs() < 1e-15);
        // a stroke too short for the cruise rate is a triangle with peak sqrt(2 A accel)
        let h = StrokeGait::new(0.1, 10.0, 120.0).unwrap();
        assert!((h.peak_rate() - 24f64.sqrt()).abs() < 1e-12 && h.cruise_time() < 1e-15);
    }

    #[test]
    fn the_full_stroke_is_optimal_at_the_default_limits() {
        let m = Model::new(&Params::default(), Dynamics::Derived).unwrap();
        let o = optimal_stroke(&m, &Limits::default(), 0.0).unwrap();
        assert!((o.amplitude - 0.8).abs() < 1e-6 && (o.rate - 10.0).abs() < 1e-5);
        assert_eq!(o.binding, vec!["phi_max", "phid_max", "phidd_max"]);
        // not below the best family (5) gait under the same limits
        let f = crate::analysis::optimize_family(&m, &Limits::default(), None, 8).unwrap();
        assert!(o.speed > f.speed, "{} vs {}", o.speed, f.speed);
    }

    #[test]
    fn waisted_stroke_is_continuous_within_its_limits_and_returns() {
        // (A, rate, waist share of the widest, accel, top_max): a capped and an uncapped peak
        for (a, r, share, acc, top) in [
            (0.8, 2.7, 0.3, 120.0, 10.0),
            (0.8, 4.0, 0.0, 120.0, 10.0),
            (0.5, 3.0, 0.7, 120.0, 6.0),
        ] {
            let w = share * WaistedStrokeGait::widest(a, r, acc);
            let g = WaistedStrokeGait::new(a, r, w, acc, top).unwrap();
            assert!(!g.is_stroke());
            let (t, k) = (g.period(), 200_000);
            let dt = t / k as f64;
            let mut prev = g.phi_phid(0.0);
            assert!((prev.0 + a).abs() < 1e-15 && prev.1 == 0.0);
            let mut crossed = f64::NAN; // the rate where phi crosses 0, rising
            for i in 1..=k {
                let (p, u) = g.phi_phid(t * i as f64 / k as f64);
                assert!(p.abs() <= a * (1.0 + 1e-12) && u.abs() <= top * (1.0 + 1e-12));
                assert!((u - prev.1).abs() <= acc * dt * (1.0 + 1e-9) + 1e-12);
                assert!((p - prev.0 - 0.5 * (u + prev.1) * dt).abs() <= acc * dt * dt);
                if prev.0 < 0.0 && p >= 0.0 {
                    crossed = u;
                }
                // inside the waist the rate is the waist's
                if p.abs() < w * (1.0 - 1e-9) {
                    assert!((u.abs() - r).abs() < 1e-9, "{p} {u}");
                }
                prev = (p, u);
            }
            assert!((crossed - r).abs() < 1e-9);
            let (p_end, u_end) = g.phi_phid(t * (1.0 - 1e-12));
            assert!((p_end + a).abs() < 1e-9 && u_end.abs() < 1e-9);
            // the peak: the highest the outer part allows, capped at top_max
            let free = (acc * (a - w) + 0.5 * r * r).sqrt();
            assert!((g.peak_rate() - free.min(top)).abs() < 1e-12);
        }
    }

    #[test]
    fn the_widest_waist_is_the_stroke_to_the_bit() {
        for (a, r) in [(0.8, 10.0), (0.8, 6.0), (0.3, 5.0)] {
            let acc = 120.0;
            let w = WaistedStrokeGait::widest(a, r, acc);
            let g = WaistedStrokeGait::new(a, r, w, acc, 10.0).unwrap();
            let s = StrokeGait::new(a, r, acc).unwrap();
            assert!(g.is_stroke());
            assert_eq!(g.period().to_bits(), s.period().to_bits());
            for i in 0..1000 {
                let t = g.period() * i as f64 / 1000.0;
                let (x, y) = (g.phi_phid(t), s.phi_phid(t));
                assert_eq!(
                    (x.0.to_bits(), x.1.to_bits()),
                    (y.0.to_bits(), y.1.to_bits())
                );
            }
        }
    }

    #[test]
    fn waisted_mean_rate_squared_is_the_integral() {
        let g = WaistedStrokeGait::new(0.8, 3.0, 0.2, 120.0, 10.0).unwrap();
        let (k, t) = (400_000, g.period());
        let s: f64 = (0..k)
            .map(|i| g.phi_phid(t * (i as f64 + 0.5) / k as f64).1.powi(2))
            .sum::<f64>()
            / k as f64;
        assert!((s - g.mean_rate_squared()).abs() < 1e-7 * s, "{s}");
    }

    #[test]
    fn a_waist_wider_than_the_stroke_or_an_unreachable_rate_is_refused() {
        let acc = 120.0;
        let widest = WaistedStrokeGait::widest(0.8, 3.0, acc);
        assert!(WaistedStrokeGait::new(0.8, 3.0, widest * 1.01, acc, 10.0).is_err());
        assert!(WaistedStrokeGait::new(0.8, 3.0, -0.1, acc, 10.0).is_err());
        assert!(WaistedStrokeGait::new(0.1, 10.0, 0.0, acc, 10.0).is_err()); // 100 > 24
        assert!(WaistedStrokeGait::new(0.8, 11.0, 0.0, acc, 10.0).is_err()); // above top_max
    }

    #[test]
    fn the_best_waisted_stroke_is_the_stroke_at_the_default_limits() {
        let m = Model::new(&Params::default(), Dynamics::Derived).unwrap();
        let o = optimal_waisted_stroke(&m, &Limits::default()).unwrap();
        // the stroke is a member, so never slower; at Table II nothing beats it by 1e-6
        assert!(o.speed >= o.stroke.speed);
        assert!(
            o.speed <= o.stroke.speed * (1.0 + 1e-6),
            "{} {}",
            o.speed,
            o.stroke.speed
        );
    }
}
