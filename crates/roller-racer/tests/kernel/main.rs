//! The core's integration tests, one module per topic, in one test binary.
//!
//! Every integration-test binary instantiates the batch's generic step (`Batch::step::<A>`,
//! with its SIMD kernels) and is optimised and linked on its own: with one binary a file,
//! building them was the slowest part of `make test`. A new topic is a module here.

mod common;

mod batch;
mod drive;
mod goal;
mod integrator;
mod newton_euler;
mod props;
mod prototype;
