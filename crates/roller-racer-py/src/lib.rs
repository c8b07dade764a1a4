//! Thin pyo3 bindings of the roller-racer kernel: conversion, GIL release, error mapping.
//! No physics here; every number that moves is computed by the `roller-racer` crate.
//!
//! Files by topic: [`convert`] (arguments, errors), [`spec`] (defaults and the keyword
//! table), [`analysis`] (closed forms and optimisations), [`batch`] (`BatchCore`).

mod analysis;
mod batch;
mod convert;
mod spec;

use pyo3::prelude::*;
use roller_racer as rr;

use analysis::*;
use batch::BatchCore;
use convert::guard;
use spec::*;

/// Panics inside [`guard`], as kernel code would on a bug: for the test that no panic
/// crosses into Python (it raises RuntimeError naming the panic).
#[pyfunction]
fn _panic(message: &str) -> PyResult<()> {
    guard(|| panic!("{message}"))
}

/// The native module `roller_racer._core`.
#[pymodule]
mod _core {
    #[pymodule_export]
    use super::{
        _panic, alpha_max, beta, default_env_config, default_limits, default_params, env_keywords,
        kx_curve, optimal_stroke, optimal_waisted_stroke, optimize_family, periodic_regime,
        periodic_regime_samples, stroke_gait, v1_dot, validate, BatchCore,
    };

    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add(
            "INFO_FIELDS",
            pyo3::types::PyTuple::new(m.py(), super::rr::info::NAMES)?,
        )?;
        m.add(
            "GOAL_INFO_FIELDS",
            pyo3::types::PyTuple::new(m.py(), super::rr::info::GOAL_NAMES)?,
        )?;
        m.add(
            "OBS_FIELDS",
            pyo3::types::PyTuple::new(m.py(), super::rr::OBS_NAMES)?,
        )?;
        m.add(
            "LIMIT_NAMES",
            pyo3::types::PyTuple::new(m.py(), super::rr::LIMIT_NAMES)?,
        )?;
        m.add(
            "PARAM_NAMES",
            pyo3::types::PyTuple::new(m.py(), super::rr::PARAM_NAMES)?,
        )?;
        Ok(())
    }
}
