//! The prototype's imperfections (issue #28): the hinge's offset, the drive's latency,
//! sensor noise and play at the joint, one module each.

mod backlash;
mod delay;
mod noise;
mod offset;
