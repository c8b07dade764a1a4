//! Thin pyo3 bindings of the roller-racer kernel: conversion, GIL release, error mapping.
//! No physics here; every number that moves is computed by the `roller-racer` crate.

use std::collections::HashMap;

use numpy::{
    PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1,
    PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::conversion::FromPyObjectOwned;
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes, PyDict};
use roller_racer as rr;

/// The kernel's error as a Python exception: IndexError for an env index out of range,
/// ValueError for every other kind (they are all bad arguments).
struct KernelError(rr::Error);

impl From<KernelError> for PyErr {
    fn from(e: KernelError) -> PyErr {
        match e.0 {
            rr::Error::IndexOutOfRange { .. } => PyIndexError::new_err(e.0.to_string()),
            other => PyValueError::new_err(other.to_string()),
        }
    }
}

fn kerr(e: rr::Error) -> PyErr {
    KernelError(e).into()
}

/// Runs kernel code and turns a panic into a RuntimeError naming it: a panic is a bug of
/// roller-racer, and it must not cross into Python as pyo3's PanicException (a
/// BaseException that `except Exception` does not catch).
fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|payload| {
        let msg = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into());
        Err(PyRuntimeError::new_err(format!(
            "internal error in roller-racer (a bug; please report it): the kernel panicked: {msg}"
        )))
    })
}

/// Kernel code run with the GIL released, under [`guard`].
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> rr::Result<T> + Send) -> PyResult<T> {
    guard(|| py.detach(f).map_err(kerr))
}

/// `repr(v)` for messages.
fn shown(v: &Bound<'_, PyAny>) -> String {
    v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
}

/// An integer argument in [lo, hi] (a Python int or anything with `__index__`, not a
/// bool): a refusal names the argument, its value and the range.
fn int_arg<T: TryFrom<i128>>(v: &Bound<'_, PyAny>, name: &str, lo: i128, hi: i128) -> PyResult<T> {
    let err = || {
        PyValueError::new_err(format!(
            "invalid {name} = {}: must be an integer in [{lo}, {hi}]",
            shown(v)
        ))
    };
    if v.is_instance_of::<PyBool>() {
        return Err(err());
    }
    let x: i128 = v
        .call_method0("__index__")
        .and_then(|i| i.extract())
        .map_err(|_| err())?;
    if x < lo || x > hi {
        return Err(err());
    }
    T::try_from(x).map_err(|_| err())
}

fn opt_int_arg<T: TryFrom<i128>>(
    v: Option<&Bound<'_, PyAny>>,
    name: &str,
    lo: i128,
    hi: i128,
) -> PyResult<Option<T>> {
    v.filter(|v| !v.is_none())
        .map(|v| int_arg(v, name, lo, hi))
        .transpose()
}

/// A float argument (a Python float or int, not a bool or a string), or None.
fn opt_float_arg(v: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<f64>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    let err = || {
        PyValueError::new_err(format!(
            "invalid {name} = {}: must be a real number",
            shown(v)
        ))
    };
    if v.is_instance_of::<PyBool>() || v.is_instance_of::<pyo3::types::PyString>() {
        return Err(err());
    }
    v.extract::<f64>().map(Some).map_err(|_| err())
}

/// A string argument, or None.
fn opt_str_arg(v: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<String>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    v.extract::<String>().map(Some).map_err(|_| {
        PyValueError::new_err(format!("invalid {name} = {}: must be a string", shown(v)))
    })
}

/// A named option (dynamics, action mode, ...) or its default.
fn opt_named<T: std::str::FromStr<Err = rr::Error>>(
    v: Option<&Bound<'_, PyAny>>,
    name: &str,
    default: T,
) -> PyResult<T> {
    opt_str_arg(v, name)?.map_or(Ok(default), |s| parse(&s))
}

/// A numpy array argument: a refusal (a wrong dtype or number of dimensions, a read-only
/// array) names the argument and what it must be.
fn array_arg<'py, A: FromPyObjectOwned<'py>>(
    v: &Bound<'py, PyAny>,
    name: &str,
    must_be: &str,
) -> PyResult<A> {
    v.extract::<A>().map_err(|e| {
        let e: PyErr = e.into();
        // numpy's borrow checking: the array is one this call already holds as another
        // argument (the same array, or a view of it)
        if e.to_string().contains("already borrowed") {
            return PyValueError::new_err(format!(
                "{name} shares memory with another array of this call: each buffer must be \
                 an array of its own"
            ));
        }
        let got = match (v.getattr("dtype"), v.getattr("shape")) {
            (Ok(d), Ok(s)) => format!("an array of dtype {d} and shape {s}"),
            _ => format!(
                "a {}",
                v.get_type().name().map_or("?".into(), |n| n.to_string())
            ),
        };
        PyValueError::new_err(format!("{name} must be {must_be}, got {got} ({e})"))
    })
}

const USIZE_MAX: i128 = usize::MAX as i128;
const U64_MAX: i128 = u64::MAX as i128;
const U32_MAX: i128 = u32::MAX as i128;

/// A dict of floats by name, or None.
fn float_dict(v: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<HashMap<String, f64>>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    let d = v.cast::<PyDict>().map_err(|_| {
        PyValueError::new_err(format!(
            "invalid {name} = {}: must be a dict of floats by name",
            shown(v)
        ))
    })?;
    let mut out = HashMap::new();
    for (k, x) in d.iter() {
        let key: String = k.extract().map_err(|_| {
            PyValueError::new_err(format!("invalid {name}: key {} is not a string", shown(&k)))
        })?;
        let val: f64 = x.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "invalid {name}[{key:?}] = {}: must be a float",
                shown(&x)
            ))
        })?;
        out.insert(key, val);
    }
    Ok(Some(out))
}

fn params_from_dict(d: Option<HashMap<String, f64>>, base: rr::Params) -> PyResult<rr::Params> {
    let mut v = base.to_array();
    if let Some(d) = d {
        for (k, x) in d {
            let Some(i) = rr::PARAM_NAMES.iter().position(|n| *n == k) else {
                return Err(PyValueError::new_err(format!(
                    "params (or domain_randomization): unknown parameter {k:?}; expected one of {:?}",
                    rr::PARAM_NAMES
                )));
            };
            v[i] = x;
        }
    }
    Ok(rr::Params::from_array(v))
}

fn params_to_dict<'py>(py: Python<'py>, p: &rr::Params) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in rr::PARAM_NAMES.iter().zip(p.to_array()) {
        d.set_item(*k, v)?;
    }
    Ok(d)
}

fn limits_from_dict(d: Option<HashMap<String, f64>>) -> PyResult<rr::Limits> {
    let mut l = rr::Limits::default();
    if let Some(d) = d {
        for (k, x) in d {
            match k.as_str() {
                "phi_max" => l.phi_max = x,
                "phid_max" => l.phid_max = x,
                "phidd_max" => l.phidd_max = x,
                _ => {
                    return Err(PyValueError::new_err(format!(
                        "limits: unknown limit {k:?}; expected phi_max, phid_max or phidd_max"
                    )))
                }
            }
        }
    }
    Ok(l)
}

fn parse<T: std::str::FromStr<Err = rr::Error>>(s: &str) -> PyResult<T> {
    s.parse::<T>().map_err(kerr)
}

/// Table II parameters with the calibrated friction, as a dict.
#[pyfunction]
fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    params_to_dict(py, &rr::Params::default())
}

/// The default drive limits, as a dict.
#[pyfunction]
fn default_limits(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let l = rr::Limits::default();
    let d = PyDict::new(py);
    d.set_item("phi_max", l.phi_max)?;
    d.set_item("phid_max", l.phid_max)?;
    d.set_item("phidd_max", l.phidd_max)?;
    Ok(d)
}

/// The env's defaults (the core's `EnvConfig::default()`), by keyword; params and limits
/// are `default_params()` and `default_limits()`.
#[pyfunction]
fn default_env_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use rr::Named;
    let c = rr::EnvConfig::default();
    let d = PyDict::new(py);
    d.set_item("dynamics", c.dynamics.name())?;
    d.set_item("dt", c.dt)?;
    d.set_item("substeps", c.substeps)?;
    d.set_item("action_mode", c.action_mode.name())?;
    d.set_item("reward_axis", c.reward_axis.name())?;
    d.set_item("heading_tau", c.heading_tau)?;
    d.set_item("ctrl_cost_weight", c.ctrl_cost_weight)?;
    d.set_item("reset_noise_scale", c.reset_noise_scale)?;
    d.set_item("phase_clock", c.phase_clock)?;
    d.set_item("max_episode_steps", c.max_episode_steps)?;
    d.set_item("score_from", c.score_from)?;
    d.set_item("min_bound", c.min_bound)?;
    d.set_item("autoreset_mode", c.autoreset.name())?;
    Ok(d)
}

/// Validates parameters (and, when given, limits against them); raises ValueError.
#[pyfunction]
#[pyo3(signature = (params, limits=None))]
fn validate(params: HashMap<String, f64>, limits: Option<HashMap<String, f64>>) -> PyResult<()> {
    guard(|| {
        let p = params_from_dict(Some(params), rr::Params::default())?;
        p.validate().map_err(kerr)?;
        if limits.is_some() {
            limits_from_dict(limits)?.validate(&p).map_err(kerr)?;
        }
        Ok(())
    })
}

/// dv1/dt of the reduced equation at (phi, phid, phidd, v1).
#[pyfunction]
#[pyo3(signature = (phi, phid, phidd, v1, params=None, dynamics="derived"))]
fn v1_dot(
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
fn beta(phi: f64, params: Option<HashMap<String, f64>>, dynamics: &str) -> PyResult<f64> {
    guard(|| {
        let p = params_from_dict(params, rr::Params::default())?;
        let model = rr::Model::new(&p, parse(dynamics)?).map_err(kerr)?;
        Ok(model.beta(phi))
    })
}

fn model_of(params: Option<HashMap<String, f64>>, dynamics: &str) -> PyResult<rr::Model> {
    guard(|| {
        let p = params_from_dict(params, rr::Params::default())?;
        rr::Model::new(&p, parse(dynamics)?).map_err(kerr)
    })
}

fn regime_dict<'py>(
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
fn periodic_regime<'py>(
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

fn tolerance(rtol: f64, atol: f64) -> PyResult<rr::analysis::Tolerance> {
    rr::analysis::Tolerance::new(rtol, atol).map_err(kerr)
}

/// The periodic regime of a gait given by samples of phi and phid at times t in [0, T)
/// (cubic Hermite interpolation, wrapped around the period).
#[pyfunction]
#[pyo3(signature = (t, phi, phid, period, params=None, dynamics="derived"))]
fn periodic_regime_samples<'py>(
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
fn kx_curve<'py>(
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
fn alpha_max(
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
fn optimize_family<'py>(
    py: Python<'py>,
    params: Option<HashMap<String, f64>>,
    limits: Option<HashMap<String, f64>>,
    period: Option<f64>,
    n_max: Option<&Bound<'_, PyAny>>,
    dynamics: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let n_max: u32 = opt_int_arg(n_max, "n_max", 0, 64)?.unwrap_or(8);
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
fn optimal_stroke<'py>(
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

/// One period of the stroke gait (amplitude, rate, accel) on a uniform mesh of `intervals`
/// intervals: (t, phi, phid, phidd) at the intervals + 1 nodes (t[0] = 0, t[-1] = T).
#[pyfunction]
fn stroke_gait(
    amplitude: f64,
    rate: f64,
    accel: f64,
    intervals: &Bound<'_, PyAny>,
) -> PyResult<StrokeSamples> {
    guard(|| {
        use rr::analysis::Gait;
        let intervals: usize = int_arg(intervals, "intervals", 1, 10_000_000)?;
        let g = rr::stroke::StrokeGait::new(amplitude, rate, accel).map_err(kerr)?;
        let period = g.period();
        let t: Vec<f64> = (0..=intervals)
            .map(|i| period * i as f64 / intervals as f64)
            .collect();
        let (phi, phid): (Vec<f64>, Vec<f64>) = t.iter().map(|&x| g.phi_phid(x)).unzip();
        let phidd = t.iter().map(|&x| g.phidd(x)).collect();
        Ok((t, phi, phid, phidd))
    })
}

/// Panics inside [`guard`], as kernel code would on a bug: for the test that no panic
/// crosses into Python (it raises RuntimeError naming the panic).
#[pyfunction]
fn _panic(message: &str) -> PyResult<()> {
    guard(|| panic!("{message}"))
}

type StrokeSamples = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);

/// n Roller Racers stepped together; the engine under every Python env class.
#[pyclass(module = "roller_racer._core")]
struct BatchCore {
    inner: rr::Batch,
}

fn slice_mut<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a mut numpy::PyReadwriteArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a mut [T]> {
    // as_slice_mut also accepts Fortran order, whose flat layout is not row-major
    if !a.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what} must be a C-contiguous array"
        )));
    }
    a.as_slice_mut()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a C-contiguous array")))
}

/// The info buffer must be (info_dim, n): field-major, one row per field.
fn check_info_shape(shape: &[usize], n: usize) -> PyResult<()> {
    if shape == [rr::info::DIM, n] {
        Ok(())
    } else {
        let got: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        Err(PyValueError::new_err(format!(
            "info must have shape ({}, {n}) (one row per field), got ({})",
            rr::info::DIM,
            got.join(", ")
        )))
    }
}

impl BatchCore {
    /// An env index in [0, num_envs): a refusal is an IndexError naming it.
    fn index_arg(&self, index: &Bound<'_, PyAny>) -> PyResult<usize> {
        let n = self.inner.num_envs();
        int_arg::<usize>(index, "index", 0, USIZE_MAX).and_then(|i| {
            if i < n {
                Ok(i)
            } else {
                Err(PyIndexError::new_err(format!(
                    "env index {i} out of range for a batch of {n}"
                )))
            }
        })
    }
}

#[pymethods]
impl BatchCore {
    #[new]
    /// Every keyword left out (or None) takes the core's default (`EnvConfig::default()`,
    /// as `default_env_config()` lists it), but for `phase_clock`, `max_episode_steps`,
    /// `domain_randomization`, `score_from` and `min_bound`, where None means none.
    #[pyo3(signature = (num_envs, seed, *, params=None, limits=None, dynamics=None, dt=None,
        substeps=None, action_mode=None, reward_axis=None, heading_tau=None,
        ctrl_cost_weight=None, reset_noise_scale=None, phase_clock=None, max_episode_steps=None,
        domain_randomization=None, score_from=None, min_bound=None, autoreset_mode=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        num_envs: &Bound<'_, PyAny>,
        seed: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyAny>>,
        limits: Option<&Bound<'_, PyAny>>,
        dynamics: Option<&Bound<'_, PyAny>>,
        dt: Option<&Bound<'_, PyAny>>,
        substeps: Option<&Bound<'_, PyAny>>,
        action_mode: Option<&Bound<'_, PyAny>>,
        reward_axis: Option<&Bound<'_, PyAny>>,
        heading_tau: Option<&Bound<'_, PyAny>>,
        ctrl_cost_weight: Option<&Bound<'_, PyAny>>,
        reset_noise_scale: Option<&Bound<'_, PyAny>>,
        phase_clock: Option<&Bound<'_, PyAny>>,
        max_episode_steps: Option<&Bound<'_, PyAny>>,
        domain_randomization: Option<&Bound<'_, PyAny>>,
        score_from: Option<&Bound<'_, PyAny>>,
        min_bound: Option<&Bound<'_, PyAny>>,
        autoreset_mode: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let d = rr::EnvConfig::default();
        let num_envs: usize = int_arg(num_envs, "num_envs", 1, USIZE_MAX)?;
        let seed: u64 = int_arg(seed, "seed", 0, U64_MAX)?;
        let max_sub = rr::MAX_SUBSTEPS as i128;
        let substeps: Option<u32> = opt_int_arg(substeps, "substeps", 1, max_sub)?;
        let max_episode_steps = opt_int_arg(max_episode_steps, "max_episode_steps", 1, U64_MAX)?;
        let params = float_dict(params, "params")?;
        let limits = float_dict(limits, "limits")?;
        let domain_randomization = float_dict(domain_randomization, "domain_randomization")?;
        let spread = match domain_randomization {
            Some(d) => Some(params_from_dict(
                Some(d),
                rr::Params::from_array([0.0; 12]),
            )?),
            None => None,
        };
        let cfg = rr::EnvConfig {
            params: params_from_dict(params, d.params)?,
            limits: limits_from_dict(limits)?,
            dynamics: opt_named(dynamics, "dynamics", d.dynamics)?,
            dt: opt_float_arg(dt, "dt")?.unwrap_or(d.dt),
            substeps: substeps.unwrap_or(d.substeps),
            action_mode: opt_named(action_mode, "action_mode", d.action_mode)?,
            reward_axis: opt_named(reward_axis, "reward_axis", d.reward_axis)?,
            heading_tau: opt_float_arg(heading_tau, "heading_tau")?.unwrap_or(d.heading_tau),
            ctrl_cost_weight: opt_float_arg(ctrl_cost_weight, "ctrl_cost_weight")?
                .unwrap_or(d.ctrl_cost_weight),
            reset_noise_scale: opt_float_arg(reset_noise_scale, "reset_noise_scale")?
                .unwrap_or(d.reset_noise_scale),
            phase_clock: opt_float_arg(phase_clock, "phase_clock")?,
            max_episode_steps,
            domain_randomization: spread,
            score_from: opt_float_arg(score_from, "score_from")?,
            min_bound: opt_float_arg(min_bound, "min_bound")?,
            autoreset: opt_named(autoreset_mode, "autoreset_mode", d.autoreset)?,
        };
        Ok(Self {
            inner: guard(|| rr::Batch::new(cfg, num_envs, seed).map_err(kerr))?,
        })
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// Length of one observation row.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Number of info fields (rows of the info buffer).
    #[getter]
    fn info_dim(&self) -> usize {
        rr::info::DIM
    }

    /// The code that steps the envs: "auto" (AVX2 lanes where the CPU has AVX2, portable
    /// lanes otherwise), "scalar", "portable" or "avx2". Every kernel gives the same bits.
    #[getter]
    fn kernel(&self) -> &'static str {
        use rr::Named;
        self.inner.kernel.name()
    }

    #[setter]
    fn set_kernel(&mut self, kernel: &str) -> PyResult<()> {
        self.inner.kernel = parse(kernel)?;
        Ok(())
    }

    /// The kernel "auto" and "avx2" stand for on this CPU.
    #[getter]
    fn resolved_kernel(&self) -> &'static str {
        match self.inner.kernel.resolve() {
            rr::Kernel::Avx2 => "avx2",
            rr::Kernel::Scalar => "scalar",
            _ => "portable",
        }
    }

    /// Time of one env step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.config().dt
    }

    /// Seeds env i with seed + i.
    fn seed(&mut self, seed: &Bound<'_, PyAny>) -> PyResult<()> {
        let seed = int_arg(seed, "seed", 0, U64_MAX)?;
        guard(|| {
            self.inner.seed(seed);
            Ok(())
        })
    }

    /// Seeds one env.
    fn seed_env(&mut self, index: &Bound<'_, PyAny>, seed: &Bound<'_, PyAny>) -> PyResult<()> {
        let index = self.index_arg(index)?;
        let seed = int_arg(seed, "seed", 0, U64_MAX)?;
        guard(|| self.inner.seed_env(index, seed).map_err(kerr))
    }

    /// Resets the envs where `mask` is true (all when None), writing their rows of
    /// `obs` (n, obs_dim) float32 and their columns of `info` (info_dim, n) float64.
    #[pyo3(signature = (obs, info, mask=None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        info: &Bound<'_, PyAny>,
        mask: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let f32_2d = "a writable float32 array of shape (num_envs, obs_dim)";
        let mut obs: PyReadwriteArray2<'_, f32> = array_arg(obs, "obs", f32_2d)?;
        let info_2d = "a writable float64 array of shape (info_dim, num_envs)";
        let mut info: PyReadwriteArray2<'_, f64> = array_arg(info, "info", info_2d)?;
        let mask: Option<PyReadonlyArray1<'_, bool>> = match mask {
            Some(m) if !m.is_none() => {
                Some(array_arg(m, "mask", "a bool array of shape (num_envs,)")?)
            }
            _ => None,
        };
        let n = self.inner.num_envs();
        check_info_shape(info.shape(), n)?;
        check_shape("obs", obs.shape(), &[n, self.inner.obs_dim()])?;
        let obs = slice_mut(&mut obs, "obs")?;
        let info = slice_mut(&mut info, "info")?;
        let mask = match &mask {
            Some(m) => {
                check_shape("mask", m.shape(), &[n])?;
                Some(c_slice(m, "mask")?)
            }
            None => None,
        };
        let inner = &mut self.inner;
        detached(py, || inner.reset(mask, obs, info))
    }

    /// Writes the current observation of every env into `obs`.
    fn observe(&self, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        let f32_2d = "a writable float32 array of shape (num_envs, obs_dim)";
        let mut obs: PyReadwriteArray2<'_, f32> = array_arg(obs, "obs", f32_2d)?;
        check_shape(
            "obs",
            obs.shape(),
            &[self.inner.num_envs(), self.inner.obs_dim()],
        )?;
        let obs = slice_mut(&mut obs, "obs")?;
        guard(|| self.inner.observe(obs).map_err(kerr))
    }

    /// One env step of every env. `actions` is a float32 or float64 array of n values
    /// (shape (n,) or (n, 1)); outputs are written into the given arrays (`info` is
    /// (info_dim, n), one row per field of INFO_FIELDS). A bad action raises ValueError and
    /// changes nothing. The GIL is released while the kernel runs.
    #[pyo3(signature = (actions, obs, reward, terminated, truncated, info, final_obs=None))]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        py: Python<'_>,
        actions: &Bound<'_, PyAny>,
        obs: &Bound<'_, PyAny>,
        reward: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
        truncated: &Bound<'_, PyAny>,
        info: &Bound<'_, PyAny>,
        final_obs: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let f32_2d = "a writable float32 array of shape (num_envs, obs_dim)";
        let mut obs: PyReadwriteArray2<'_, f32> = array_arg(obs, "obs", f32_2d)?;
        let vec_f64 = "a writable float64 array of shape (num_envs,)";
        let mut reward: PyReadwriteArray1<'_, f64> = array_arg(reward, "reward", vec_f64)?;
        let flags = "a writable bool array of shape (num_envs,)";
        let mut terminated: PyReadwriteArray1<'_, bool> =
            array_arg(terminated, "terminated", flags)?;
        let mut truncated: PyReadwriteArray1<'_, bool> = array_arg(truncated, "truncated", flags)?;
        let info_2d = "a writable float64 array of shape (info_dim, num_envs)";
        let mut info: PyReadwriteArray2<'_, f64> = array_arg(info, "info", info_2d)?;
        let final_obs: Option<PyReadwriteArray2<'_, f32>> = match final_obs {
            Some(f) if !f.is_none() => Some(array_arg(f, "final_obs", f32_2d)?),
            _ => None,
        };
        let (n, od) = (self.inner.num_envs(), self.inner.obs_dim());
        check_info_shape(info.shape(), n)?;
        check_shape("obs", obs.shape(), &[n, od])?;
        check_shape("reward", reward.shape(), &[n])?;
        check_shape("terminated", terminated.shape(), &[n])?;
        check_shape("truncated", truncated.shape(), &[n])?;
        if let Some(f) = &final_obs {
            check_shape("final_obs", f.shape(), &[n, od])?;
        }
        let mut final_obs = final_obs;
        let fin = match final_obs.as_mut() {
            Some(f) => Some(slice_mut(f, "final_obs")?),
            None => None,
        };
        let out = rr::StepOutput {
            obs: slice_mut(&mut obs, "obs")?,
            reward: slice_mut(&mut reward, "reward")?,
            terminated: slice_mut(&mut terminated, "terminated")?,
            truncated: slice_mut(&mut truncated, "truncated")?,
            info: slice_mut(&mut info, "info")?,
            final_obs: fin,
        };
        let inner = &mut self.inner;
        if let Ok(a) = actions.extract::<PyReadonlyArray2<'_, f32>>() {
            check_action_shape(a.shape(), n)?;
            let s = c_slice(&a, "actions")?;
            detached(py, || inner.step(s, out))
        } else if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, f32>>() {
            check_action_shape(a.shape(), n)?;
            let s = c_slice(&a, "actions")?;
            detached(py, || inner.step(s, out))
        } else if let Ok(a) = actions.extract::<PyReadonlyArray2<'_, f64>>() {
            check_action_shape(a.shape(), n)?;
            let s = c_slice(&a, "actions")?;
            detached(py, || inner.step(s, out))
        } else if let Ok(a) = actions.extract::<PyReadonlyArray1<'_, f64>>() {
            check_action_shape(a.shape(), n)?;
            let s = c_slice(&a, "actions")?;
            detached(py, || inner.step(s, out))
        } else if actions
            .getattr("dtype")
            .and_then(|d| d.getattr("name"))
            .is_ok_and(|d| d.to_string() == "float32" || d.to_string() == "float64")
            && actions
                .getattr("ndim")
                .and_then(|d| d.extract::<usize>())
                .is_ok_and(|d| d == 1 || d == 2)
        {
            // the dtype and dimensions fit: the array is borrowed by this call already
            Err(PyValueError::new_err(
                "actions share memory with an output buffer of this call (obs, reward, \
                 terminated, truncated, info or final_obs): pass them in an array of their own",
            ))
        } else {
            let desc = match actions.getattr("dtype") {
                Ok(d) => format!(
                    "an array of dtype {d} and shape {}",
                    actions.getattr("shape")?
                ),
                Err(_) => format!("a {}", actions.get_type().name()?),
            };
            Err(PyValueError::new_err(format!(
                "actions must be a float32 or float64 numpy array of shape ({n},) or ({n}, 1), got {desc}"
            )))
        }
    }

    /// Seconds for `steps` batch steps run inside the kernel (no Python per step) on a copy
    /// of this batch, with `threads` rayon threads (0: all cores). For benchmarks.
    #[pyo3(signature = (steps, threads=None))]
    fn bench(
        &self,
        py: Python<'_>,
        steps: &Bound<'_, PyAny>,
        threads: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<f64> {
        let steps: usize = int_arg(steps, "steps", 1, USIZE_MAX)?;
        let threads: usize = opt_int_arg(threads, "threads", 0, 1024)?.unwrap_or(0);
        let inner = &self.inner;
        detached(py, || inner.bench(steps, threads))
    }

    /// The exact state of the batch (dynamic state, random streams, parameters) as bytes.
    fn get_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let bytes = guard(|| Ok(self.inner.get_state()))?;
        Ok(PyBytes::new(py, &bytes))
    }

    /// Restores a state from get_state(); a foreign or corrupted state raises ValueError
    /// and changes nothing.
    fn set_state(&mut self, state: &Bound<'_, PyAny>) -> PyResult<()> {
        let bytes = state.cast::<PyBytes>().map_err(|_| {
            PyValueError::new_err(format!(
                "invalid state: must be the bytes of get_state(), got a {}",
                state
                    .get_type()
                    .name()
                    .map_or("?".into(), |n| n.to_string())
            ))
        })?;
        guard(|| self.inner.set_state(bytes.as_bytes()).map_err(kerr))
    }

    /// The state of env i as a dict.
    fn env_state<'py>(
        &self,
        py: Python<'py>,
        index: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let index = self.index_arg(index)?;
        let s = guard(|| self.inner.env_state(index).map_err(kerr))?;
        let d = PyDict::new(py);
        d.set_item("p", s.p)?;
        d.set_item("phi", s.phi)?;
        d.set_item("phid", s.u)?;
        d.set_item("psi", s.psi)?;
        d.set_item("x", s.x)?;
        d.set_item("y", s.y)?;
        d.set_item("axis_x", s.axis_x)?;
        d.set_item("axis_y", s.axis_y)?;
        d.set_item("steps", s.steps)?;
        d.set_item("needs_reset", s.needs_reset)?;
        Ok(d)
    }

    /// The parameters env i runs with now (they differ per env under domain randomization).
    fn env_params<'py>(
        &self,
        py: Python<'py>,
        index: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let index = self.index_arg(index)?;
        let p = guard(|| Ok(self.inner.model(index).map_err(kerr)?.params))?;
        params_to_dict(py, &p)
    }

    /// Each env's bound (m/s) as the info reports it: the best stroke's speed of the vehicle
    /// it runs now, NaN where bounds are not measured (neither score_from nor min_bound).
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let b = guard(|| Ok(self.inner.bounds()))?;
        Ok(numpy::PyArray1::from_vec(py, b))
    }

    /// A top-down RGB frame of env i, (height, width, 3) uint8. `trace` is an (k, 2)
    /// float64 array of past hinge positions; the view is centred at (center_x, center_y)
    /// and shows `view_width` metres across.
    #[pyo3(signature = (index, trace, center_x, center_y, view_width, width, height))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: &Bound<'_, PyAny>,
        trace: &Bound<'py, PyAny>,
        center_x: f64,
        center_y: f64,
        view_width: f64,
        width: &Bound<'_, PyAny>,
        height: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let index = self.index_arg(index)?;
        let trace: PyReadonlyArray2<'py, f64> =
            array_arg(trace, "trace", "a float64 array of shape (k, 2)")?;
        let max = rr::render::MAX_DIM as i128;
        let width: usize = int_arg(width, "width", 1, max)?;
        let height: usize = int_arg(height, "height", 1, max)?;
        let s = guard(|| self.inner.env_state(index).map_err(kerr))?;
        let p = guard(|| Ok(self.inner.model(index).map_err(kerr)?.params))?;
        if trace.shape()[1] != 2 {
            return Err(PyValueError::new_err(format!(
                "trace must have shape (k, 2), got {:?}",
                trace.shape()
            )));
        }
        let flat = c_slice(&trace, "trace")?;
        let pts: Vec<[f64; 2]> = flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        let view = rr::View {
            center_x,
            center_y,
            width_m: view_width,
        };
        let mut buf = vec![0u8; guard(|| rr::render::frame_len(width, height).map_err(kerr))?];
        detached(py, || {
            rr::render_frame(&p, &s, &pts, view, width, height, &mut buf)
        })?;
        let arr = numpy::PyArray1::from_vec(py, buf);
        arr.reshape([height, width, 3])
    }
}

fn c_slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a [T]> {
    let err = || PyValueError::new_err(format!("{what} must be a C-contiguous array"));
    if !a.is_c_contiguous() {
        return Err(err());
    }
    a.as_slice().map_err(|_| err())
}

/// A buffer's shape must be exactly the batch's (its length alone would let a (3, 8) buffer
/// pass for a (4, 6) batch, with misaligned rows).
fn check_shape(what: &str, shape: &[usize], expected: &[usize]) -> PyResult<()> {
    if shape == expected {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must have shape {expected:?}, got {shape:?}"
        )))
    }
}

fn check_action_shape(shape: &[usize], n: usize) -> PyResult<()> {
    let ok = match shape {
        [m] => *m == n,
        [m, 1] => *m == n,
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "actions must have shape ({n},) or ({n}, 1), got {shape:?}"
        )))
    }
}

/// The native module `roller_racer._core`.
#[pymodule]
mod _core {
    #[pymodule_export]
    use super::{
        _panic, alpha_max, beta, default_env_config, default_limits, default_params, kx_curve,
        optimal_stroke, optimize_family, periodic_regime, periodic_regime_samples, stroke_gait,
        v1_dot, validate, BatchCore,
    };

    #[pymodule_init]
    fn init(m: &pyo3::Bound<'_, pyo3::types::PyModule>) -> pyo3::PyResult<()> {
        use pyo3::types::PyModuleMethods;
        m.add("__version__", env!("CARGO_PKG_VERSION"))?;
        m.add(
            "INFO_FIELDS",
            pyo3::types::PyTuple::new(m.py(), super::rr::info::NAMES)?,
        )?;
        Ok(())
    }
}
