//! Physical parameters (the paper's Table II), drive limits and the choice of equation.

use crate::error::{check, Result};

/// Mass and geometry of the two platforms, SI units (docs/dynamics.md §1, §9).
///
/// `a1`, `a2` are signed offsets of the centres of mass from the wheel-pair centres along
/// each platform's axis (2018 convention); every other field is a positive size, the
/// friction coefficients `k1`, `k2` (kg/s, on each wheel's rolling speed) are >= 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Mass of platform 1 (kg).
    pub m1: f64,
    /// Mass of platform 2 (kg).
    pub m2: f64,
    /// Moment of inertia of platform 1 about its centre of mass (kg m^2).
    pub i1: f64,
    /// Moment of inertia of platform 2 about its centre of mass (kg m^2).
    pub i2: f64,
    /// Offset of platform 1's centre of mass beyond C1, away from the hinge (m).
    pub a1: f64,
    /// Offset of platform 2's centre of mass from C2 along +x2 (m).
    pub a2: f64,
    /// Distance from the hinge P to C1 (m).
    pub c1: f64,
    /// Distance from the hinge P to C2 (m).
    pub c2: f64,
    /// Half track of wheel pair 1 (m).
    pub b1: f64,
    /// Half track of wheel pair 2 (m).
    pub b2: f64,
    /// Viscous friction of each wheel of pair 1 (kg/s).
    pub k1: f64,
    /// Viscous friction of each wheel of pair 2 (kg/s).
    pub k2: f64,
}

impl Default for Params {
    /// Table II of the paper, with the calibrated friction k1 = k2 = 0.012 kg/s.
    fn default() -> Self {
        Self {
            m1: 0.61,
            m2: 0.33,
            i1: 0.034,
            i2: 0.009,
            a1: 0.029,
            a2: 0.0013,
            c1: 0.19,
            c2: 0.05,
            b1: 0.077,
            b2: 0.075,
            k1: 0.012,
            k2: 0.012,
        }
    }
}

/// Names of the fields of [`Params`] in their canonical order.
pub const PARAM_NAMES: [&str; 12] = [
    "m1", "m2", "I1", "I2", "a1", "a2", "c1", "c2", "b1", "b2", "k1", "k2",
];

impl Params {
    /// The fields in the order of [`PARAM_NAMES`].
    pub fn to_array(&self) -> [f64; 12] {
        [
            self.m1, self.m2, self.i1, self.i2, self.a1, self.a2, self.c1, self.c2, self.b1,
            self.b2, self.k1, self.k2,
        ]
    }

    /// Inverse of [`Params::to_array`]; no validation.
    pub fn from_array(v: [f64; 12]) -> Self {
        Self {
            m1: v[0],
            m2: v[1],
            i1: v[2],
            i2: v[3],
            a1: v[4],
            a2: v[5],
            c1: v[6],
            c2: v[7],
            b1: v[8],
            b2: v[9],
            k1: v[10],
            k2: v[11],
        }
    }

    /// Checks each field on its own: finite, positive sizes, signed offsets, friction >= 0.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in PARAM_NAMES.iter().zip(self.to_array()) {
            check(v.is_finite(), name, v, "must be finite")?;
        }
        let positive = [
            ("m1", self.m1),
            ("m2", self.m2),
            ("I1", self.i1),
            ("I2", self.i2),
            ("c1", self.c1),
            ("c2", self.c2),
            ("b1", self.b1),
            ("b2", self.b2),
        ];
        for (name, v) in positive {
            check(v > 0.0, name, v, "must be > 0")?;
        }
        check(self.k1 >= 0.0, "k1", self.k1, "must be >= 0")?;
        check(self.k2 >= 0.0, "k2", self.k2, "must be >= 0")?;
        crate::dynamics::Model::check_finite(self)?;
        Ok(())
    }

    /// J1 = I1 + I2 + m1 a1^2 + m2 (a2^2 + c1^2 - c2^2) (docs/dynamics.md §2).
    pub fn j1(&self) -> f64 {
        self.i1
            + self.i2
            + self.m1 * self.a1 * self.a1
            + self.m2 * (self.a2 * self.a2 + self.c1 * self.c1 - self.c2 * self.c2)
    }

    /// S1 = c1 cos(phi) + c2, the denominator of the reconstruction (docs/dynamics.md §3).
    pub fn s1(&self, phi: f64) -> f64 {
        self.c1 * phi.cos() + self.c2
    }
}

/// The drive's limits (docs/dynamics.md §6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Joint limit |phi| <= phi_max (rad).
    pub phi_max: f64,
    /// Rate limit |phid| <= phid_max (rad/s).
    pub phid_max: f64,
    /// Acceleration limit |phidd| <= phidd_max (rad/s^2).
    pub phidd_max: f64,
}

/// The limits' names, in the order of [`Limits::to_array`] (the keys of the `limits`
/// keyword's dict).
pub const LIMIT_NAMES: [&str; 3] = ["phi_max", "phid_max", "phidd_max"];

impl Default for Limits {
    fn default() -> Self {
        Self {
            phi_max: 0.8,
            phid_max: 10.0,
            phidd_max: 120.0,
        }
    }
}

/// How far S1 must stay from zero over the joint range, as a fraction of c1 + c2:
/// the reduced equation divides by S1, so near S1 = 0 it is stiff and then singular.
pub const S1_MARGIN: f64 = 0.05;

impl Limits {
    /// The limits in the order of [`LIMIT_NAMES`].
    pub fn to_array(&self) -> [f64; 3] {
        [self.phi_max, self.phid_max, self.phidd_max]
    }

    /// The limits from an array in the order of [`LIMIT_NAMES`].
    pub fn from_array(v: [f64; 3]) -> Self {
        Self {
            phi_max: v[0],
            phid_max: v[1],
            phidd_max: v[2],
        }
    }

    /// Checks the limits on their own and against the geometry of `params`.
    pub fn validate(&self, params: &Params) -> Result<()> {
        check(
            self.phi_max.is_finite() && self.phi_max > 0.0,
            "phi_max",
            self.phi_max,
            "must be finite and > 0",
        )?;
        check(
            self.phi_max < std::f64::consts::PI,
            "phi_max",
            self.phi_max,
            "must be < pi",
        )?;
        check(
            self.phid_max.is_finite() && self.phid_max > 0.0,
            "phid_max",
            self.phid_max,
            "must be finite and > 0",
        )?;
        check(
            self.phidd_max.is_finite() && self.phidd_max > 0.0,
            "phidd_max",
            self.phidd_max,
            "must be finite and > 0",
        )?;
        // S1 decreases with |phi| on [0, pi], so its minimum over the range is at phi_max.
        let margin = S1_MARGIN * (params.c1 + params.c2);
        let s1 = params.s1(self.phi_max);
        if s1 < margin {
            let singular = (-params.c2 / params.c1).clamp(-1.0, 1.0).acos();
            return Err(crate::Error::InvalidParameter {
                field: "phi_max",
                value: self.phi_max,
                requirement: format!(
                    "S1 = c1 cos(phi_max) + c2 = {s1:.6} must stay >= {margin:.6} \
                     (S1 vanishes at phi = {singular:.4} rad for these c1, c2)"
                ),
            });
        }
        // den = J1 sin^2 + M S1^2 is positive when J1 >= 0; with J1 < 0 both terms fall
        // with |phi|, so phi_max is again the worst case.
        let p = params;
        let j1 = p.j1();
        let sin = self.phi_max.sin();
        let den = j1 * sin * sin + (p.m1 + p.m2) * s1 * s1;
        // (negated so that a NaN is refused too)
        if !(den > 1e-9 * (p.m1 + p.m2) * (p.c1 + p.c2).powi(2) && den.is_finite()) {
            return Err(crate::Error::InvalidParameter {
                field: "phi_max",
                value: self.phi_max,
                requirement: format!(
                    "the inertia term J1 sin^2(phi) + M S1^2 = {den:.3e} must stay > 0 over the joint range"
                ),
            });
        }
        Ok(())
    }
}

/// Which form of the reduced equation to integrate (docs/dynamics.md §2, §4, §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Dynamics {
    /// The 2018 paper's eq. (2.6): Newtonian mechanics of the device.
    #[default]
    Derived,
    /// The paper's eq. (3) exactly as printed (with its transcription errors).
    Printed,
}
