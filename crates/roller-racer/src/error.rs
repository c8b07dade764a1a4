//! The one error type of the kernel. Every variant is a caller mistake that leaves the
//! state it was called on unchanged; the Python bindings map each to ValueError.

use thiserror::Error;

/// Errors returned by the kernel.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A physical parameter, a drive limit or an env option is out of its allowed range.
    #[error("invalid {field} = {value}: {requirement}")]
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
