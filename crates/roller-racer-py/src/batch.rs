//! `BatchCore`: n envs of the core's `Batch`, stepped on numpy buffers with the GIL released.

use numpy::{
    PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadwriteArray1,
    PyReadwriteArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyIndexError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use roller_racer as rr;

use crate::convert::*;

/// n Roller Racers stepped together; the engine under every Python env class.
#[pyclass(module = "roller_racer._core")]
pub(crate) struct BatchCore {
    inner: rr::Batch,
}

pub(crate) fn slice_mut<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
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
pub(crate) fn check_info_shape(shape: &[usize], dim: usize, n: usize) -> PyResult<()> {
    if shape == [dim, n] {
        Ok(())
    } else {
        let got: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        Err(PyValueError::new_err(format!(
            "info must have shape ({dim}, {n}) (one row per field), got ({})",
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
    /// The keywords are the core's table's (`ENV_KEYWORDS`, `rr::KEYWORDS`). Every keyword
    /// left out (or None) takes the core's default (`EnvConfig::default()`, as
    /// `default_env_config()` lists it), but for the optional ones (`phase_clock`,
    /// `max_episode_steps`, `domain_randomization`, `score_from`, `min_bound`), where None
    /// means none.
    #[pyo3(signature = (num_envs, seed, **kwargs))]
    fn new(
        num_envs: &Bound<'_, PyAny>,
        seed: &Bound<'_, PyAny>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let num_envs: usize = int_arg(num_envs, "num_envs", 1, USIZE_MAX)?;
        let seed: u64 = int_arg(seed, "seed", 0, U64_MAX)?;
        let mut cfg = rr::EnvConfig::default();
        for (name, v) in kwargs.into_iter().flat_map(|d| d.iter()) {
            let name: String = name.extract()?;
            let Some(k) = rr::keyword(&name) else {
                return Err(PyTypeError::new_err(format!(
                    "BatchCore() got an unexpected keyword argument '{name}'; the keywords are {}",
                    rr::KEYWORDS
                        .iter()
                        .map(|k| k.name)
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            };
            if let Some(value) = keyword_value(k, &v)? {
                k.set(&mut cfg, value).map_err(kerr)?;
            }
        }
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

    /// Number of info fields (rows of the info buffer): those of INFO_FIELDS, and with a
    /// goal those of GOAL_INFO_FIELDS after them.
    #[getter]
    fn info_dim(&self) -> usize {
        self.inner.info_dim()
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
        use rr::Named;
        self.inner.kernel.resolve().name()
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
        check_info_shape(info.shape(), self.inner.info_dim(), n)?;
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

    /// Writes into `info` (info_dim, n) float64 the info of each env where `mask` is true as
    /// its reset wrote it, from its state now: the start of the episode a same-step
    /// autoreset has just begun.
    fn reset_info(&mut self, info: &Bound<'_, PyAny>, mask: &Bound<'_, PyAny>) -> PyResult<()> {
        let info_2d = "a writable float64 array of shape (info_dim, num_envs)";
        let mut info: PyReadwriteArray2<'_, f64> = array_arg(info, "info", info_2d)?;
        let mask: PyReadonlyArray1<'_, bool> =
            array_arg(mask, "mask", "a bool array of shape (num_envs,)")?;
        let n = self.inner.num_envs();
        check_info_shape(info.shape(), self.inner.info_dim(), n)?;
        check_shape("mask", mask.shape(), &[n])?;
        let info = slice_mut(&mut info, "info")?;
        let mask = c_slice(&mask, "mask")?;
        guard(|| self.inner.reset_info_of(mask, info).map_err(kerr))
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
        check_info_shape(info.shape(), self.inner.info_dim(), n)?;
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
        let offset = guard(|| self.inner.phi_offset(index).map_err(kerr))?;
        d.set_item("phi_offset", offset)?;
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

pub(crate) fn check_action_shape(shape: &[usize], n: usize) -> PyResult<()> {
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
