//! The one error type of the kernel. Every variant is a caller mistake that leaves the
//! state it was called on unchanged; the Python bindings map each to ValueError.

use thiserror::Error;

/// Errors returned by the kernel.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A physical parameter, a drive limit or an env option is out of its allowed range.
    #[error("invalid {field} = {}: {requirement}", Shown(*.value))]
    InvalidParameter {
        /// The field's name as the user spells it (`m1`, `phi_max`, `dt`, ...).
        field: &'static str,
        /// The offending value (NaN and inf are shown as such).
        value: f64,
        /// The bound it broke, in words.
        requirement: String,
    },
    /// A named option has a value outside its set (an unknown mode, say).
    #[error("invalid {field}: {message}")]
    InvalidOption {
        /// The option's name.
        field: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// A buffer handed to the kernel has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    ShapeMismatch {
        /// Which buffer.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length it must have.
        expected: usize,
    },
    /// An action is NaN or infinite.
    #[error("action[{index}] is not finite ({value})")]
    NonFiniteAction {
        /// Index of the first offending env.
        index: usize,
        /// The value found there.
        value: f64,
    },
    /// An env index out of range.
    #[error("env index {index} out of range for a batch of {num_envs}")]
    IndexOutOfRange {
        /// The index asked for.
        index: usize,
        /// The batch size.
        num_envs: usize,
    },
    /// A size whose buffers cannot be allocated (their byte count overflows or the memory
    /// is not there); nothing was allocated.
    #[error("{what} = {count} is too large: its buffers cannot be allocated")]
    TooLarge {
        /// The size's name (`num_envs`, say).
        what: &'static str,
        /// The size asked for.
        count: usize,
    },
    /// `set_state` was given bytes that are not a state of this batch.
    #[error("invalid state: {0}")]
    InvalidState(String),
}

/// A number as a message shows it: plain where that is short, in exponent form where
/// plain notation would be long (`1e300` has 301 digits plainly), NaN and inf as such.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shown(pub f64);

impl std::fmt::Display for Shown {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = self.0;
        let a = v.abs();
        if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// Shorthand for results of the kernel.
pub type Result<T> = std::result::Result<T, Error>;

pub(crate) fn check(cond: bool, field: &'static str, value: f64, requirement: &str) -> Result<()> {
    if cond {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            field,
            value,
            requirement: requirement.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_shows_its_value_briefly() {
        let e = |value: f64| {
            Error::InvalidParameter {
                field: "dt",
                value,
                requirement: "must be > 0".into(),
            }
            .to_string()
        };
        assert_eq!(e(-1e300), "invalid dt = -1e300: must be > 0");
        assert_eq!(e(2.5e-9), "invalid dt = 2.5e-9: must be > 0");
        assert_eq!(e(-0.02), "invalid dt = -0.02: must be > 0");
        assert_eq!(e(123456.0), "invalid dt = 123456: must be > 0");
        assert_eq!(e(f64::NAN), "invalid dt = NaN: must be > 0");
        assert_eq!(e(f64::NEG_INFINITY), "invalid dt = -inf: must be > 0");
        assert_eq!(e(0.0), "invalid dt = 0: must be > 0");
    }
}
