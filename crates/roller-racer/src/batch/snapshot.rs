//! The exact state of a batch as bytes (for pickling and `set_state`), its format and its
//! checks.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::dynamics::Model;
use crate::error::{Error, Result};
use crate::params::Params;

use super::columns::row;
use super::step::{in_f32_range, state_in_f32_range, F32_MAX};
use super::{Batch, EnvConfig, EnvState};

impl Batch {
    /// The exact state of the whole batch (dynamic state, random streams, per-env
    /// parameters) as bytes, for [`Batch::set_state`] and pickling.
    pub fn get_state(&self) -> Vec<u8> {
        let record = record_bytes(&self.ctx.cfg);
        let mut w = Vec::with_capacity(64 + self.n * record);
        w.extend_from_slice(MAGIC);
        w.extend_from_slice(&STATE_VERSION.to_le_bytes());
        w.extend_from_slice(&self.ctx.cfg.fingerprint().to_le_bytes());
        w.extend_from_slice(&(self.n as u64).to_le_bytes());
        let st = &self.state;
        for i in 0..self.n {
            for v in st.values_at(i) {
                w.extend_from_slice(&v.to_le_bytes());
            }
            w.extend_from_slice(&st.steps[i].to_le_bytes());
            w.push(st.needs_reset[i] as u8);
            let r = &st.rngs[i];
            w.extend_from_slice(&r.get_seed());
            w.extend_from_slice(&r.get_stream().to_le_bytes());
            w.extend_from_slice(&r.get_word_pos().to_le_bytes());
            for v in st.models[i].params.to_array() {
                w.extend_from_slice(&v.to_le_bytes());
            }
            let d = self.ctx.cfg.action_delay as usize;
            for v in &st.delayed_of(i, d) {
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
        let expected = HEADER_BYTES + self.n * record_bytes(&self.ctx.cfg) + 8;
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
            let mut f = [0.0; row::DIM];
            for v in f.iter_mut() {
                *v = r.f64();
            }
            let steps = r.u64();
            let flag = r.byte();
            if flag > 1 {
                return Err(bad(format!("env {i}: bad reset flag {flag}")));
            }
            let s = EnvState::from_rows(f, steps, flag == 1);
            validate_episode(&self.ctx.cfg, &f).map_err(|m| bad(format!("env {i}: {m}")))?;
            validate_env_state(&self.ctx.cfg, &s, f[row::OFFSET])
                .map_err(|m| bad(format!("env {i}: {m}")))?;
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
                .and_then(|_| self.ctx.cfg.hinge_limits().validate(&params))
                .map_err(|e| bad(format!("env {i}: {e}")))?;
            if let Some(spread) = &self.ctx.cfg.domain_randomization {
                check_within_spread(&self.ctx.cfg.params, spread, &params)
                    .map_err(|m| bad(format!("env {i}: {m}")))?;
            }
            let d = self.ctx.cfg.action_delay as usize;
            let mut queue = [0.0; super::MAX_ACTION_DELAY as usize];
            for (k, v) in queue[..d].iter_mut().enumerate() {
                *v = r.f64();
                if !(-1.0..=1.0).contains(v) {
                    return Err(bad(format!(
                        "env {i}: the action on its way to the drive in slot {k} is {v}, \
                         outside [-1, 1]"
                    )));
                }
            }
            next.state.view().queue(i).copy_from_slice(&queue[..d]);
            next.state.models[i] = Model::new_unchecked(&params, self.ctx.cfg.dynamics);
            // the episode's rows first: set_env_state keeps them
            let mut episode = next.state.values_at(i);
            for k in row::EPISODE {
                episode[k] = f[k];
            }
            next.state.view().set_values(i, episode);
            next.set_env_state(i, &s)?;
            let trig = [f[row::SPHI], f[row::CPHI], f[row::SPSI], f[row::CPSI]];
            check_trig(trig).map_err(|m| bad(format!("env {i}: {m}")))?;
            // the carried values, not the library's that set_env_state put there
            next.state.view().set_values(i, f);
            let mut rng = ChaCha8Rng::from_seed(seed);
            rng.set_stream(stream);
            rng.set_word_pos(word_pos);
            next.state.rngs[i] = rng;
            if !state_in_f32_range(&next.ctx, &next.state.view(), i) {
                return Err(bad(format!(
                    "env {i}: its observation is not finite in float32"
                )));
            }
        }
        *self = next;
        Ok(())
    }
}

/// Checks a state as a fresh configuration would produce one: every value finite and within
/// float32's range (as a step's are), the joint within the drive's limits (the drive's
/// angle: the true one less the env's `offset`), a unit axis, a step count the truncation
/// has not passed.
pub(super) fn validate_env_state(
    cfg: &EnvConfig,
    s: &EnvState,
    offset: f64,
) -> std::result::Result<(), String> {
    let named = [
        ("p", s.p),
        ("phi", s.phi),
        ("phid", s.u),
        ("psi", s.psi),
        ("x", s.x),
        ("y", s.y),
        ("axis_x", s.axis_x),
        ("axis_y", s.axis_y),
    ];
    if let Some((name, v)) = named.iter().find(|(_, v)| !v.is_finite()) {
        return Err(format!("{name} = {v} is not finite"));
    }
    if !in_f32_range(named.iter().map(|(_, v)| *v)) {
        return Err(format!(
            "the state's values must stay within float32's range (|value| <= {F32_MAX:e} \
             together), got {named:?}"
        ));
    }
    if let Some(m) = cfg.max_episode_steps {
        if s.steps > m {
            return Err(format!(
                "steps = {} exceeds max_episode_steps = {m} (the episode would have ended)",
                s.steps
            ));
        }
    }
    // the range the step clamps the true angle to: the drive's, moved by the offset
    let (lo, hi) = (-cfg.limits.phi_max + offset, cfg.limits.phi_max + offset);
    if !(lo..=hi).contains(&s.phi) {
        return Err(if offset == 0.0 {
            format!(
                "|phi| = {} exceeds phi_max = {}",
                s.phi.abs(),
                cfg.limits.phi_max
            )
        } else {
            format!(
                "phi = {} is outside the drive's limits moved by the env's offset {offset}: \
                 [{lo}, {hi}]",
                s.phi
            )
        });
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

/// The rows an episode holds apart from the numerics: finite and within float32's range, a
/// bound the configuration could have drawn (none where bounds are not measured, at least
/// `min_bound`), and an offset it could have drawn (within `phi_offset_spread` of
/// `phi_offset`, with a rounding allowance of a few ulps).
fn validate_episode(cfg: &EnvConfig, f: &[f64; row::DIM]) -> std::result::Result<(), String> {
    let named = [
        ("bound", f[row::BOUND]),
        ("the score's x0", f[row::X0]),
        ("the score's y0", f[row::Y0]),
        ("the score's heading", f[row::SCORE_PSI]),
        ("phi_offset", f[row::OFFSET]),
        ("the goal's x", f[row::GX]),
        ("the goal's y", f[row::GY]),
        ("the goal's distance", f[row::GD0]),
    ];
    for (name, v) in named {
        if !(v.is_finite() && v.abs() <= F32_MAX) {
            return Err(format!(
                "{name} = {v} is not finite within float32's range (|value| <= {F32_MAX:e})"
            ));
        }
    }
    let b = f[row::BOUND];
    if !cfg.measures_bound() && b != 0.0 {
        return Err(format!(
            "bound = {b}, but this configuration measures no bound (it holds 0)"
        ));
    }
    if let Some(m) = cfg.min_bound {
        if b < m {
            return Err(format!("bound = {b} is below min_bound = {m}"));
        }
    }
    // the play: the gap within +-backlash (a few ulps of rounding), the hinge's rate no
    // faster than the drive can go
    let (gap, uh) = (f[row::GAP], f[row::UH]);
    let b = cfg.backlash;
    let slack = if b > 0.0 { 1e-9 * b + 1e-12 } else { 0.0 };
    if gap.is_nan() || gap.abs() > b + slack {
        return Err(format!(
            "the play's gap {gap} rad is outside +-backlash = {b}"
        ));
    }
    let fastest = cfg.limits.phid_max * (1.0 + 1e-9);
    if uh.is_nan() || uh.abs() > fastest {
        return Err(format!(
            "the hinge's rate {uh} rad/s is beyond phid_max = {}",
            cfg.limits.phid_max
        ));
    }
    // the last observation's noise: none without obs_noise; a Box-Muller draw is within
    // sqrt(-2 ln 2^-53) = 8.6 standard deviations
    for k in 0..super::OBS_BASE {
        let z = f[row::NOISE + k];
        if z.is_nan() || z.abs() > 9.0 * cfg.obs_noise {
            return Err(format!(
                "the last observation's noise in component {k} is {z}, not a draw of \
                 obs_noise = {}",
                cfg.obs_noise
            ));
        }
    }
    // the goal: none without one; with one, at a distance the configuration draws, that
    // distance from the start (the origin)
    let (gx, gy, d0) = (f[row::GX], f[row::GY], f[row::GD0]);
    if !cfg.has_goal() {
        if (gx, gy, d0) != (0.0, 0.0, 0.0) {
            return Err(format!(
                "the goal is ({gx}, {gy}) at {d0} m, but this configuration has no goal \
                 (it holds 0)"
            ));
        }
    } else {
        let (lo, hi) = (cfg.goal_min_distance, cfg.goal_max_distance);
        let slack = 4.0 * f64::EPSILON * hi;
        let r = (gx * gx + gy * gy).sqrt();
        let drawn = d0 >= lo - slack && d0 <= hi + slack && (r - d0).abs() <= slack;
        if !drawn {
            return Err(format!(
                "the goal ({gx}, {gy}) at {d0} m is not a goal this configuration draws (at \
                 that distance from the start, within [goal_min_distance, goal_max_distance] \
                 = [{lo}, {hi}] m)"
            ));
        }
    }
    let (off, c, s) = (f[row::OFFSET], cfg.phi_offset, cfg.phi_offset_spread);
    let slack = if s > 0.0 {
        4.0 * f64::EPSILON * (c.abs() + s)
    } else {
        0.0
    };
    if !(off >= c - s - slack && off <= c + s + slack) {
        return Err(format!(
            "the env's offset {off} rad is not one this configuration draws (phi_offset = \
             {c}, phi_offset_spread = {s})"
        ));
    }
    Ok(())
}

/// Under domain randomisation each parameter of an env was drawn within its relative spread
/// of the base value (with a rounding allowance of a few ulps).
fn check_within_spread(
    base: &Params,
    spread: &Params,
    p: &Params,
) -> std::result::Result<(), String> {
    let names = crate::params::PARAM_NAMES;
    for ((name, b), (s, v)) in names
        .iter()
        .zip(base.to_array())
        .zip(spread.to_array().into_iter().zip(p.to_array()))
    {
        let (lo, hi) = (b * (1.0 - s), b * (1.0 + s));
        let slack = 4.0 * f64::EPSILON * b.abs();
        if !(v >= lo.min(hi) - slack && v <= hi.max(lo) + slack) {
            return Err(format!(
                "{name} = {v} is outside the domain randomisation's range [{}, {}] \
                 (base {b}, relative spread {s})",
                lo.min(hi),
                hi.max(lo)
            ));
        }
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

const MAGIC: &[u8; 4] = b"RRST";
const STATE_VERSION: u32 = 5;
const HEADER_BYTES: usize = 4 + 4 + 8 + 8;
const RECORD_BYTES: usize = row::DIM * 8 + 8 + 1 + 32 + 8 + 16 + 12 * 8;

/// Bytes of one env's record: the rows, the step count and reset flag, the stream, the
/// parameters, and the `action_delay` actions on their way to the drive.
fn record_bytes(cfg: &EnvConfig) -> usize {
    RECORD_BYTES + 8 * cfg.action_delay as usize
}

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
pub(super) struct Fnv(u64);

impl Fnv {
    pub(super) fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
    pub(super) fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    pub(super) fn u64(&mut self, v: u64) {
        self.bytes(&v.to_le_bytes());
    }
    pub(super) fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    pub(super) fn finish(&self) -> u64 {
        self.0
    }
}
