//! The prototype's imperfections (issue #28): the hinge's offset, the drive's latency,
//! sensor noise and play at the joint, one module each. One test binary for all four: each
//! binary of the release profile is linked on its own with thin LTO, which costs a minute.

#[path = "../common/mod.rs"]
mod common;

mod backlash;
mod delay;
mod noise;
mod offset;
