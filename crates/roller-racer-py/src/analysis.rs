//! The analysis of the paper's periodic solutions and of the stroke gait: the closed forms
//! and optimisations of the core's `analysis` and `stroke` modules, one function each.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use roller_racer as rr;
use std::collections::HashMap;

use crate::convert::*;

/// dv1/dt of the reduced equation at (phi, phid, phidd, v1).
#[pyfunction]
#[pyo3(signature = (phi, phid, phidd, v1, params=None, dynamics="derived"))]
pub(crate) fn v1_dot(
    phi: f64,
    phid: f64,
    phidd: f64,
    v1: f64,
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<f64> {
    guard(|| {
        let p = params_from_dict(params, rr::Params::default())?;
        let model = rr::Model::new(&p, parse(dynamics)?).map_err(kerr)?;
        Ok(model.v1_dot(phi, phid, phidd, v1))
    })
}

/// beta(phi), the coefficient of phidd in dv1/dt.
#[pyfunction]
#[pyo3(signature = (phi, params=None, dynamics="derived"))]
pub(crate) fn beta(
    phi: f64,
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<f64> {
    guard(|| {
        let p = params_from_dict(params, rr::Params::default())?;
        let model = rr::Model::new(&p, parse(dynamics)?).map_err(kerr)?;
        Ok(model.beta(phi))
    })
}

pub(crate) fn model_of(
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<rr::Model> {
    guard(|| {
        let p = params_from_dict(params, rr::Params::default())?;
        rr::Model::new(&p, parse(dynamics)?).map_err(kerr)
    })
}

pub(crate) fn regime_dict<'py>(
    py: Python<'py>,
    r: &rr::analysis::PeriodicRegime,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kx", r.kx)?;
    d.set_item("psi_star", r.psi_star)?;
    d.set_item("p0", r.p0)?;
    d.set_item("v1_0", r.v1_0)?;
    d.set_item("lambda", r.lambda)?;
    d.set_item("dx", r.dx)?;
    d.set_item("dy", r.dy)?;
    d.set_item("heading_turn", r.heading_turn)?;
    d.set_item("radius", r.radius)?;
    d.set_item("steps", r.steps)?;
    Ok(d)
}

/// The periodic regime of the family (5) gait (alpha, N, T, phi0): k_x, psi*, p(0), v1(0),
/// the monodromy factor, the displacement per period, heading turned and circle radius.
#[pyfunction]
#[pyo3(signature = (alpha, n, period=1.0, phi0=0.0, params=None, dynamics="derived", rtol=1e-10, atol=1e-12))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn periodic_regime<'py>(
    py: Python<'py>,
    alpha: f64,
    n: &Bound<'_, PyAny>,
    period: f64,
    phi0: f64,
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
    rtol: f64,
    atol: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let n: u32 = int_arg(n, "N", 0, U32_MAX)?;
    let model = model_of(params, dynamics)?;
    let tol = tolerance(rtol, atol)?;
    let gait = guard(|| rr::analysis::FamilyGait::new(alpha, n, period, phi0).map_err(kerr))?;
    let r = detached(py, || rr::analysis::periodic_regime(&model, &gait, tol))?;
    regime_dict(py, &r)
}

pub(crate) fn tolerance(rtol: f64, atol: f64) -> PyResult<rr::analysis::Tolerance> {
    rr::analysis::Tolerance::new(rtol, atol).map_err(kerr)
}

/// The periodic regime of a gait given by samples of phi and phid at times t in [0, T)
/// (cubic Hermite interpolation, wrapped around the period).
#[pyfunction]
#[pyo3(signature = (t, phi, phid, period, params=None, dynamics="derived"))]
pub(crate) fn periodic_regime_samples<'py>(
    py: Python<'py>,
    t: Vec<f64>,
    phi: Vec<f64>,
    phid: Vec<f64>,
    period: f64,
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let model = model_of(params, dynamics)?;
    let gait = guard(|| rr::analysis::SampledGait::new(period, t, phi, phid).map_err(kerr))?;
    let tol = rr::analysis::Tolerance::default();
    let r = detached(py, || rr::analysis::periodic_regime(&model, &gait, tol))?;
    regime_dict(py, &r)
}

/// k_x of the family (5) gait at each amplitude (phi0 = 0), computed in parallel.
#[pyfunction]
#[pyo3(signature = (alphas, n, period=1.0, params=None, dynamics="derived"))]
pub(crate) fn kx_curve<'py>(
    py: Python<'py>,
    alphas: PyReadonlyArray1<'py, f64>,
    n: &Bound<'_, PyAny>,
    period: f64,
    params: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let n: u32 = int_arg(n, "N", 0, U32_MAX)?;
    let model = model_of(params, dynamics)?;
    let a = c_slice(&alphas, "alphas")?;
    let v = detached(py, || rr::analysis::family_kx_curve(&model, a, n, period))?;
    Ok(numpy::PyArray1::from_vec(py, v))
}

/// The largest amplitude of the family (5) gait (N, T) within the limits, and the limit
/// that sets it.
#[pyfunction]
#[pyo3(signature = (n, period, limits=None))]
pub(crate) fn alpha_max(
    n: &Bound<'_, PyAny>,
    period: f64,
    limits: Option<HashMap<String, f64>>,
) -> PyResult<(f64, &'static str)> {
    guard(|| {
        let n: u32 = int_arg(n, "N", 0, U32_MAX)?;
        let l = limits_from_dict(limits)?;
        l.validate(&rr::Params::default()).map_err(kerr)?;
        let (a, b) = rr::analysis::alpha_max(&l, n, period).map_err(kerr)?;
        Ok((a, b.name()))
    })
}

/// The best family (5) gait under the limits: dict(speed, N, alpha, T, binding).
#[pyfunction]
#[pyo3(signature = (params=None, limits=None, period=None, n_max=None, dynamics="derived"))]
pub(crate) fn optimize_family<'py>(
    py: Python<'py>,
    params: Option<HashMap<String, f64>>,
    limits: Option<HashMap<String, f64>>,
    period: Option<f64>,
    n_max: Option<&Bound<'_, PyAny>>,
    dynamics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    use rr::analysis::{DEFAULT_MAX_SHARPNESS, MAX_SHARPNESS};
    let n_max: u32 =
        opt_int_arg(n_max, "n_max", 0, MAX_SHARPNESS as i128)?.unwrap_or(DEFAULT_MAX_SHARPNESS);
    let model = model_of(params, dynamics)?;
    let l = limits_from_dict(limits)?;
    let o = detached(py, || {
        rr::analysis::optimize_family(&model, &l, period, n_max)
    })?;
    let d = PyDict::new(py);
    d.set_item("speed", o.speed)?;
    d.set_item("N", o.n)?;
    d.set_item("alpha", o.alpha)?;
    d.set_item("T", o.period)?;
    d.set_item("binding", o.binding)?;
    Ok(d)
}

/// The best stroke gait (the closed form of the optimal-control bound): dict(speed,
/// reward_rate, ctrl_cost, amplitude, rate, accel, T, binding, regime).
#[pyfunction]
#[pyo3(signature = (params=None, limits=None, ctrl_cost_weight=0.0, dynamics="derived"))]
pub(crate) fn optimal_stroke<'py>(
    py: Python<'py>,
    params: Option<HashMap<String, f64>>,
    limits: Option<HashMap<String, f64>>,
    ctrl_cost_weight: f64,
    dynamics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let model = model_of(params, dynamics)?;
    let l = limits_from_dict(limits)?;
    let o = detached(py, || {
        rr::stroke::optimal_stroke(&model, &l, ctrl_cost_weight)
    })?;
    let d = PyDict::new(py);
    d.set_item("speed", o.speed)?;
    d.set_item("reward_rate", o.reward_rate)?;
    d.set_item("ctrl_cost", o.ctrl_cost)?;
    d.set_item("amplitude", o.amplitude)?;
    d.set_item("rate", o.rate)?;
    d.set_item("accel", o.accel)?;
    d.set_item("T", o.period)?;
    d.set_item("binding", o.binding)?;
    d.set_item("regime", regime_dict(py, &o.regime)?)?;
    Ok(d)
}

/// The best waisted stroke under the limits (`rr::stroke::optimal_waisted_stroke`): a dict
/// (speed, amplitude, rate, waist, peak, T, stroke_speed).
#[pyfunction]
#[pyo3(signature = (params=None, limits=None, dynamics="derived"))]
pub(crate) fn optimal_waisted_stroke<'py>(
    py: Python<'py>,
    params: Option<HashMap<String, f64>>,
    limits: Option<HashMap<String, f64>>,
    dynamics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let model = model_of(params, dynamics)?;
    let l = limits_from_dict(limits)?;
    let o = detached(py, || rr::stroke::optimal_waisted_stroke(&model, &l))?;
    let d = PyDict::new(py);
    d.set_item("speed", o.speed)?;
    d.set_item("amplitude", o.amplitude)?;
    d.set_item("rate", o.rate)?;
    d.set_item("waist", o.waist)?;
    d.set_item("peak", o.peak)?;
    d.set_item("T", o.period)?;
    d.set_item("stroke_speed", o.stroke.speed)?;
    Ok(d)
}

/// One period of the stroke gait (amplitude, rate, accel) on a uniform mesh of `intervals`
/// intervals: (t, phi, phid, phidd) at the intervals + 1 nodes (t[0] = 0, t[-1] = T).
#[pyfunction]
pub(crate) fn stroke_gait(
    amplitude: f64,
    rate: f64,
    accel: f64,
    intervals: &Bound<'_, PyAny>,
) -> PyResult<rr::stroke::StrokeSamples> {
    let max = rr::stroke::MAX_SAMPLE_INTERVALS as i128;
    let intervals: usize = int_arg(intervals, "intervals", 1, max)?;
    guard(|| {
        let g = rr::stroke::StrokeGait::new(amplitude, rate, accel).map_err(kerr)?;
        g.samples(intervals).map_err(kerr)
    })
}
