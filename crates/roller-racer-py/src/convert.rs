//! Conversion between Python and the kernel: arguments (with the refusals that name them),
//! the keyword table's values, and the kernel's errors and panics as Python exceptions.

use numpy::PyUntypedArrayMethods;
use pyo3::conversion::FromPyObjectOwned;
use pyo3::exceptions::{PyIndexError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};
use roller_racer as rr;
use std::collections::HashMap;

/// The kernel's error as a Python exception: IndexError for an env index out of range,
/// ValueError for every other kind (they are all bad arguments).
pub(crate) struct KernelError(rr::Error);

impl From<KernelError> for PyErr {
    fn from(e: KernelError) -> PyErr {
        match e.0 {
            rr::Error::IndexOutOfRange { .. } => PyIndexError::new_err(e.0.to_string()),
            other => PyValueError::new_err(other.to_string()),
        }
    }
}

pub(crate) fn kerr(e: rr::Error) -> PyErr {
    KernelError(e).into()
}

/// Runs kernel code and turns a panic into a RuntimeError naming it: a panic is a bug of
/// roller-racer, and it must not cross into Python as pyo3's PanicException (a
/// BaseException that `except Exception` does not catch).
pub(crate) fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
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
pub(crate) fn detached<T: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> rr::Result<T> + Send,
) -> PyResult<T> {
    guard(|| py.detach(f).map_err(kerr))
}

/// `repr(v)` for messages.
pub(crate) fn shown(v: &Bound<'_, PyAny>) -> String {
    v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
}

/// An integer argument in [lo, hi] (a Python int or anything with `__index__`, not a
/// bool): a refusal names the argument, its value and the range.
pub(crate) fn int_arg<T: TryFrom<i128>>(
    v: &Bound<'_, PyAny>,
    name: &str,
    lo: i128,
    hi: i128,
) -> PyResult<T> {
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

pub(crate) fn opt_int_arg<T: TryFrom<i128>>(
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
pub(crate) fn opt_float_arg(v: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<f64>> {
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
pub(crate) fn opt_str_arg(v: Option<&Bound<'_, PyAny>>, name: &str) -> PyResult<Option<String>> {
    let Some(v) = v.filter(|v| !v.is_none()) else {
        return Ok(None);
    };
    v.extract::<String>().map(Some).map_err(|_| {
        PyValueError::new_err(format!("invalid {name} = {}: must be a string", shown(v)))
    })
}

/// A numpy array argument: a refusal (a wrong dtype or number of dimensions, a read-only
/// array) names the argument and what it must be.
pub(crate) fn array_arg<'py, A: FromPyObjectOwned<'py>>(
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

pub(crate) const USIZE_MAX: i128 = usize::MAX as i128;
pub(crate) const U64_MAX: i128 = u64::MAX as i128;
pub(crate) const U32_MAX: i128 = u32::MAX as i128;

/// A dict of floats by name, or None.
pub(crate) fn float_dict(
    v: Option<&Bound<'_, PyAny>>,
    name: &str,
) -> PyResult<Option<HashMap<String, f64>>> {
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

pub(crate) fn params_from_dict(
    d: Option<HashMap<String, f64>>,
    base: rr::Params,
) -> PyResult<rr::Params> {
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

/// A keyword's Python value as the core's, by the keyword's kind; None where a left-out
/// value means the default (None is "none" for the optional kinds).
pub(crate) fn keyword_value(k: &rr::Keyword, v: &Bound<'_, PyAny>) -> PyResult<Option<rr::Value>> {
    use rr::{Kind, Value};
    let name = k.name;
    let value = match k.kind {
        Kind::Params => float_dict(Some(v), name)?
            .map(|d| params_from_dict(Some(d), rr::Params::default()).map(Value::Params))
            .transpose()?,
        Kind::Limits => float_dict(Some(v), name)?
            .map(|d| limits_from_dict(Some(d)).map(Value::Limits))
            .transpose()?,
        Kind::Spread => Some(Value::Spread(
            float_dict(Some(v), name)?
                .map(|d| params_from_dict(Some(d), rr::Params::from_array([0.0; 12])))
                .transpose()?,
        )),
        Kind::Name(_) => opt_str_arg(Some(v), name)?.map(Value::Name),
        Kind::Float => opt_float_arg(Some(v), name)?.map(Value::Float),
        Kind::OptionalFloat => Some(Value::OptionalFloat(opt_float_arg(Some(v), name)?)),
        Kind::Int { min, max } => {
            opt_int_arg(Some(v), name, min as i128, max as i128)?.map(Value::Int)
        }
        Kind::OptionalInt { min, max } => Some(Value::OptionalInt(opt_int_arg(
            Some(v),
            name,
            min as i128,
            max as i128,
        )?)),
    };
    Ok(value)
}

/// A single-valued keyword's value as a Python object.
pub(crate) fn value_to_py(py: Python<'_>, v: rr::Value) -> PyResult<Py<PyAny>> {
    use rr::Value;
    Ok(match v {
        Value::Name(s) => s.into_pyobject(py)?.into_any().unbind(),
        Value::Float(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::OptionalFloat(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::Int(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::OptionalInt(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::Params(p) | Value::Spread(Some(p)) => params_to_dict(py, &p)?.into_any().unbind(),
        Value::Limits(l) => limits_to_dict(py, &l)?.into_any().unbind(),
        Value::Spread(None) => py.None(),
    })
}

pub(crate) fn params_to_dict<'py>(py: Python<'py>, p: &rr::Params) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in rr::PARAM_NAMES.iter().zip(p.to_array()) {
        d.set_item(*k, v)?;
    }
    Ok(d)
}

pub(crate) fn limits_from_dict(d: Option<HashMap<String, f64>>) -> PyResult<rr::Limits> {
    let mut v = rr::Limits::default().to_array();
    if let Some(d) = d {
        for (k, x) in d {
            let Some(i) = rr::LIMIT_NAMES.iter().position(|n| *n == k) else {
                return Err(PyValueError::new_err(format!(
                    "limits: unknown limit {k:?}; expected {}",
                    listed(&rr::LIMIT_NAMES)
                )));
            };
            v[i] = x;
        }
    }
    Ok(rr::Limits::from_array(v))
}

pub(crate) fn limits_to_dict<'py>(py: Python<'py>, l: &rr::Limits) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in rr::LIMIT_NAMES.iter().zip(l.to_array()) {
        d.set_item(*k, v)?;
    }
    Ok(d)
}

/// `a`, `a or b`, `a, b or c`.
pub(crate) fn listed(names: &[&str]) -> String {
    match names.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        Some((last, _)) => last.to_string(),
        None => String::new(),
    }
}

pub(crate) fn parse<T: std::str::FromStr<Err = rr::Error>>(s: &str) -> PyResult<T> {
    s.parse::<T>().map_err(kerr)
}

pub(crate) fn c_slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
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
pub(crate) fn check_shape(what: &str, shape: &[usize], expected: &[usize]) -> PyResult<()> {
    if shape == expected {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must have shape {expected:?}, got {shape:?}"
        )))
    }
}
