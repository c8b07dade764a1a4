//! What the core declares about an env, exported: its defaults, its keyword table and the
//! checks of parameters and limits.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use roller_racer as rr;
use std::collections::HashMap;

use crate::convert::*;

/// Table II parameters with the calibrated friction, as a dict.
#[pyfunction]
pub(crate) fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    params_to_dict(py, &rr::Params::default())
}

/// The default drive limits, as a dict.
#[pyfunction]
pub(crate) fn default_limits(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    limits_to_dict(py, &rr::Limits::default())
}

/// The env's defaults (the core's `EnvConfig::default()`), by keyword, for every keyword
/// of a single value (params, limits and domain_randomization are `default_params()`,
/// `default_limits()` and none).
#[pyfunction]
pub(crate) fn default_env_config(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    for k in rr::KEYWORDS {
        match k.default_value() {
            rr::Value::Params(_) | rr::Value::Limits(_) | rr::Value::Spread(_) => {}
            v => d.set_item(k.name, value_to_py(py, v)?)?,
        }
    }
    Ok(d)
}

/// One row of `env_keywords()`: name, kind, choices, episodes, goal.
pub(crate) type KeywordRow = (&'static str, &'static str, Py<PyAny>, bool, bool);

/// The core's keyword table: one `(name, kind, choices, episodes, goal)` per keyword, in
/// order (`kind` is "params", "limits", "spread", "name", "float", "optional float", "int"
/// or "optional int"; `choices` are a name's accepted values, or an int's `(min, max)`;
/// `goal`: a keyword of the goal-reaching task, which only the goal envs take).
#[pyfunction]
pub(crate) fn env_keywords(py: Python<'_>) -> PyResult<Vec<KeywordRow>> {
    rr::KEYWORDS
        .iter()
        .map(|k| {
            let choices = match k.kind {
                rr::Kind::Name(names) => names.into_pyobject(py)?.into_any().unbind(),
                rr::Kind::Int { min, max } | rr::Kind::OptionalInt { min, max } => {
                    (min, max).into_pyobject(py)?.into_any().unbind()
                }
                _ => py.None(),
            };
            Ok((k.name, k.kind.label(), choices, k.episodes, k.goal))
        })
        .collect()
}

/// Validates parameters (and, when given, limits against them); raises ValueError.
#[pyfunction]
#[pyo3(signature = (params, limits=None))]
pub(crate) fn validate(
    params: HashMap<String, f64>,
    limits: Option<HashMap<String, f64>>,
) -> PyResult<()> {
    guard(|| {
        let p = params_from_dict(Some(params), rr::Params::default())?;
        p.validate().map_err(kerr)?;
        if limits.is_some() {
            limits_from_dict(limits)?.validate(&p).map_err(kerr)?;
        }
        Ok(())
    })
}
