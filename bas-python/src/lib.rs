//! The native half of the `bas` Python package: policies decided by bas-runtime's own
//! [`Controller`], problem specs, logged data and training by bas-trainer.
//!
//! The Python half (`python/bas/`) is the API people call: it turns numpy arrays,
//! pandas DataFrames, CSV paths and Minari datasets into the column tables read here,
//! and adds the Gymnasium helpers. Nothing here reads or writes a file: Python reads the
//! bytes, so a missing file is Python's own `FileNotFoundError`, and nothing is left
//! behind on error.
#![deny(unsafe_code)]

use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use bas_trainer::logged::{self, Coverage, Logged};
use bas_trainer::samples::{ActionSet, Columns};
use bas_trainer::{Problem, TrainConfig, TrainError};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

create_exception!(
    _bas,
    BasError,
    PyException,
    "Base class of every error the bas package raises."
);
create_exception!(
    _bas,
    SpecError,
    BasError,
    "A problem spec or a training setting is invalid (the message names the key)."
);
create_exception!(
    _bas,
    DataError,
    BasError,
    "Logged transitions are malformed: a missing column, a non-finite value, a bad shape."
);
create_exception!(
    _bas,
    BlobError,
    BasError,
    "A policy blob does not load (truncated, corrupted, unsupported)."
);
create_exception!(
    _bas,
    DecideError,
    BasError,
    "The runtime refused a state: the wrong length, or NaN or an infinity in it."
);

/// The Python exception of a trainer error, its message the Rust error's one line.
fn py_err(e: TrainError) -> PyErr {
    let msg = e.to_string();
    match e {
        TrainError::Spec(_) | TrainError::Setting(_) | TrainError::Config(_) => {
            SpecError::new_err(msg)
        }
        TrainError::Csv { .. } | TrainError::Samples(_) => DataError::new_err(msg),
        TrainError::Blob { .. } | TrainError::Policy(_) => BlobError::new_err(msg),
        TrainError::Decide(_) => DecideError::new_err(msg),
        _ => BasError::new_err(msg),
    }
}

type Ctl<'a> = Controller<'a>;

self_cell::self_cell!(
    /// A blob and the runtime's controller over it (which borrows the blob).
    struct Loaded {
        owner: Vec<u8>,
        #[covariant]
        dependent: Ctl,
    }
);

/// A policy blob and its controller: the native side of `bas.Policy`.
#[pyclass(module = "bas._bas", name = "_Policy")]
struct PyPolicy {
    loaded: Loaded,
}

#[pymethods]
impl PyPolicy {
    /// Checks `blob` (header, sizes, CRC) as the firmware does; `source` prefixes errors.
    #[staticmethod]
    #[pyo3(signature = (blob, source=None))]
    fn from_bytes(blob: Vec<u8>, source: Option<&str>) -> PyResult<Self> {
        let loaded = Loaded::try_new(blob, |b| Policy::new_checked(b).map(Controller::new))
            .map_err(|e| {
                py_err(match source {
                    Some(s) => TrainError::blob(s, e),
                    None => TrainError::Policy(e),
                })
            })?;
        Ok(PyPolicy { loaded })
    }

    /// The blob's bytes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, self.loaded.borrow_owner())
    }

    /// State variables.
    #[getter]
    fn state_dim(&self) -> usize {
        self.loaded.borrow_dependent().policy().state_dim()
    }

    /// Action variables.
    #[getter]
    fn action_dim(&self) -> usize {
        self.loaded.borrow_dependent().policy().actions().len()
    }

    /// Forgets between-call state (AAM's), as at the start of an episode.
    fn reset(&mut self) {
        self.loaded.with_dependent_mut(|_, c| c.reset());
    }

    /// Decides each row of `states` (float32, shape (N, state_dim)) in order with this
    /// controller, within `budget` modelled cycles each: (actions (N, action_dim) float32,
    /// bits (N,) uint8, truncated (N,) bool).
    #[pyo3(signature = (states, budget=None))]
    #[allow(clippy::type_complexity)]
    fn decide_batch<'py>(
        &mut self,
        py: Python<'py>,
        states: PyReadonlyArray2<'py, f32>,
        budget: Option<u32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<u8>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let view = states.as_array();
        let (n, sd) = view.dim();
        let ad = self.action_dim();
        check_width(sd, self.state_dim())?;
        let budget = budget.unwrap_or(UNLIMITED);
        let mut actions = Vec::with_capacity(n * ad);
        let mut bits = Vec::with_capacity(n);
        let mut truncated = Vec::with_capacity(n);
        let mut row = vec![0f32; sd];
        let result = self.loaded.with_dependent_mut(|_, ctl| {
            for (i, r) in view.rows().into_iter().enumerate() {
                // A strided (non-contiguous) row is copied, so that any array decides.
                for (x, v) in row.iter_mut().zip(r.iter()) {
                    *x = *v;
                }
                let d = ctl
                    .decide(&row, budget, &mut SimCounter::new())
                    .map_err(|e| (i, e))?;
                actions.extend_from_slice(&d.action);
                bits.push(d.bits);
                truncated.push(d.truncated);
            }
            Ok(())
        });
        result.map_err(|(i, e)| {
            DecideError::new_err(format!("state {i}: {}", TrainError::Decide(e)))
        })?;
        let actions = numpy::ndarray::Array2::from_shape_vec((n, ad), actions)
            .map_err(|e| BasError::new_err(e.to_string()))?;
        Ok((
            actions.into_pyarray(py),
            bits.into_pyarray(py),
            truncated.into_pyarray(py),
        ))
    }

    /// Decides one state (float32, shape (state_dim,)): (action (action_dim,) float32,
    /// bits, truncated).
    #[pyo3(signature = (state, budget=None))]
    fn decide_one<'py>(
        &mut self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f32>,
        budget: Option<u32>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, u8, bool)> {
        check_width(state.len()?, self.state_dim())?;
        let budget = budget.unwrap_or(UNLIMITED);
        let d = match state.as_slice() {
            Ok(s) => self
                .loaded
                .with_dependent_mut(|_, c| c.decide(s, budget, &mut SimCounter::new())),
            Err(_) => {
                let s: Vec<f32> = state.as_array().iter().copied().collect();
                self.loaded
                    .with_dependent_mut(|_, c| c.decide(&s, budget, &mut SimCounter::new()))
            }
        }
        .map_err(|e| py_err(TrainError::Decide(e)))?;
        Ok((PyArray1::from_slice(py, &d.action), d.bits, d.truncated))
    }

    /// What the blob holds and costs, as JSON: the runtime's view (`firmware-sim info
    /// --json`'s fields) and the blob's contents (`bas-trainer inspect --json`).
    fn info_json(&self) -> String {
        let ctl = self.loaded.borrow_dependent();
        let policy = ctl.policy();
        let blob = self.loaded.borrow_owner();
        let v = serde_json::json!({
            "domain": policy.domain(),
            "controller": policy.controller().name(),
            "state_dim": policy.state_dim(),
            "action_dim": policy.actions().len(),
            "blob_bytes": blob.len(),
            "query_cycles": ctl.query_cycles(),
            "full_decision_queries": firmware_sim::cycles::full_decision_queries(policy),
            "full_decision_cycles": firmware_sim::cycles::full_decision_cycles(ctl),
            "inspect": bas_trainer::inspect::to_json(policy, blob.len()),
        });
        v.to_string()
    }

    /// The blob as a C header whose symbols start with `name`, with the variables'
    /// names, units and bounds from `problem` when given.
    #[pyo3(signature = (name, source, problem=None))]
    fn c_header(&self, name: &str, source: &str, problem: Option<&PyProblem>) -> PyResult<String> {
        if !bas_trainer::export::valid_name(name) {
            return Err(SpecError::new_err(format!(
                "name {name}: a C identifier (letters, digits, '_', not starting with a digit)"
            )));
        }
        let policy = self.loaded.borrow_dependent().policy();
        Ok(bas_trainer::export::c_header(
            self.loaded.borrow_owner(),
            policy,
            problem.map(|p| &p.inner),
            name,
            source,
        ))
    }
}

fn check_width(given: usize, expected: usize) -> PyResult<()> {
    if given == expected {
        Ok(())
    } else {
        Err(DecideError::new_err(format!(
            "a state has {given} values, but the policy has {expected} state variables"
        )))
    }
}

/// A problem spec: the native side of `bas.Problem`.
#[pyclass(module = "bas._bas", name = "_Problem")]
#[derive(Clone)]
struct PyProblem {
    inner: Problem,
}

#[pymethods]
impl PyProblem {
    /// Reads a spec from TOML text; `file` names it in errors.
    #[staticmethod]
    fn from_toml(text: &str, file: &str) -> PyResult<Self> {
        let inner = Problem::from_toml(text, file).map_err(|e| py_err(e.into()))?;
        Ok(PyProblem { inner })
    }

    /// The spec as TOML, which `from_toml` reads back equal.
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// The problem's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    /// State names, in order.
    #[getter]
    fn state_names(&self) -> Vec<String> {
        Columns::of(&self.inner).states
    }

    /// Action names, in order.
    #[getter]
    fn action_names(&self) -> Vec<String> {
        Columns::of(&self.inner).actions
    }

    /// The actions a random logger should draw from, as the trainer draws them:
    /// `("grid", values per variable)` (each variable uniformly from its own grid) or
    /// `("listed", action vectors)` (uniformly one of them).
    fn action_set(&self) -> PyResult<(&'static str, Vec<Vec<f64>>)> {
        let cfg = TrainConfig::new(self.inner.clone());
        Ok(match cfg.action_set().map_err(py_err)? {
            ActionSet::Grid { vars } => ("grid", vars),
            ActionSet::Listed(list) => ("listed", list),
        })
    }

    /// Each state variable as (name, unit or None, [lo, hi]).
    fn states(&self) -> Vec<(String, Option<String>, [f64; 2])> {
        let s = &self.inner.states;
        s.iter()
            .map(|v| (v.name.clone(), v.unit.clone(), v.bounds))
            .collect()
    }

    /// Each action variable as (name, unit or None, [lo, hi], bits).
    fn actions(&self) -> Vec<(String, Option<String>, [f64; 2], u8)> {
        let a = &self.inner.actions;
        a.iter()
            .map(|v| (v.name.clone(), v.unit.clone(), v.range, v.bits))
            .collect()
    }
}

/// Transitions read against a problem: the native side of the data given to
/// `bas.check` and `bas.train`.
#[pyclass(module = "bas._bas", name = "_Logged")]
struct PyLogged {
    inner: Logged,
}

#[pymethods]
impl PyLogged {
    /// Reads CSV bytes (a file's, read by Python) with the problem's columns; `source`
    /// names them in errors.
    #[staticmethod]
    fn from_csv(problem: &PyProblem, bytes: &[u8], source: &str) -> PyResult<Self> {
        let p = &problem.inner;
        let inner = logged::read_bytes(bytes, Path::new(source), &Columns::of(p), Some(p))
            .map_err(py_err)?;
        Ok(PyLogged { inner })
    }

    /// Reads a table of equal-length float64 columns, by name, exactly as the CSV of the
    /// same columns would be read (the same checks and messages); each row is the line
    /// after the header, as in that CSV.
    #[staticmethod]
    fn from_columns(
        problem: &PyProblem,
        names: Vec<String>,
        columns: Vec<PyReadonlyArray1<'_, f64>>,
        source: &str,
    ) -> PyResult<Self> {
        let text = csv_text(&names, &columns, source)?;
        Self::from_csv(problem, text.as_bytes(), source)
    }

    /// Transitions.
    fn __len__(&self) -> usize {
        self.inner.samples.rows.len()
    }

    /// Distinct episodes.
    #[getter]
    fn episodes(&self) -> usize {
        self.inner.episodes
    }

    /// Columns that were not used.
    #[getter]
    fn ignored(&self) -> Vec<String> {
        self.inner.ignored.clone()
    }

    /// The reader's warnings (rows out of order).
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings()
    }

    /// `bas-trainer check --json`'s report for these data against `problem`.
    fn coverage_json(&self, problem: &PyProblem) -> PyResult<String> {
        let cov = Coverage::of(&self.inner, &problem.inner);
        let mut warnings = self.inner.warnings();
        warnings.extend(cov.warnings());
        let v = serde_json::json!({
            "coverage": cov,
            "ignored_columns": self.inner.ignored,
            "warnings": warnings,
        });
        Ok(v.to_string())
    }
}

/// The CSV text of `columns`: Rust's shortest round-trip form of each f64, so the CSV
/// reader sees exactly these values, and NaN as `NaN` (which it refuses by name).
fn csv_text(
    names: &[String],
    columns: &[PyReadonlyArray1<'_, f64>],
    source: &str,
) -> PyResult<String> {
    if names.len() != columns.len() {
        return Err(DataError::new_err(format!(
            "{source}: {} names for {} columns",
            names.len(),
            columns.len()
        )));
    }
    for n in names {
        if n.contains([',', '"', '\n', '\r']) {
            return Err(DataError::new_err(format!(
                "{source}: column name {n:?} holds a comma, quote or line break"
            )));
        }
    }
    let views: Vec<_> = columns.iter().map(|c| c.as_array()).collect();
    let rows = views.first().map_or(0, |v| v.len());
    if let Some((n, v)) = names.iter().zip(&views).find(|(_, v)| v.len() != rows) {
        return Err(DataError::new_err(format!(
            "{source}: column '{n}' has {} values, but '{}' has {rows}",
            v.len(),
            names[0]
        )));
    }
    let mut text = names.join(",");
    text.push('\n');
    text.reserve(rows * names.len() * 12);
    for i in 0..rows {
        for (k, v) in views.iter().enumerate() {
            if k > 0 {
                text.push(',');
            }
            let _ = write!(text, "{}", v[i]);
        }
        text.push('\n');
    }
    Ok(text)
}

/// Calls a Python callable `(done, total)` from the trainer's threads; the first error it
/// raises is kept and raised when training returns.
struct PyProgress {
    callback: Py<PyAny>,
    total: AtomicU64,
    done: AtomicU64,
    error: Mutex<Option<PyErr>>,
}

impl PyProgress {
    fn call(&self, done: u64) {
        let total = self.total.load(Ordering::Relaxed);
        Python::attach(|py| {
            if let Err(e) = self.callback.call1(py, (done, total)) {
                if let Ok(mut slot) = self.error.lock() {
                    slot.get_or_insert(e);
                }
            }
        });
    }
}

impl bas_trainer::Progress for PyProgress {
    fn start(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
        self.call(0);
    }
    fn advance(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        self.call(done);
    }
}

/// Trains `problem` on `data` (seed `seed`, with mirror images if `mirror`): the blob and
/// the training report as JSON. The GIL is released while learning.
#[pyfunction]
#[pyo3(signature = (problem, data, seed=0, mirror=false, progress=None))]
fn train<'py>(
    py: Python<'py>,
    problem: &PyProblem,
    data: &PyLogged,
    seed: u64,
    mirror: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<(Bound<'py, PyBytes>, String)> {
    let mut cfg = TrainConfig::new(problem.inner.clone());
    cfg.seed = seed;
    cfg.mirror = mirror;
    let samples = &data.inner.samples;
    let trained = match progress {
        Some(callback) => {
            let p = PyProgress {
                callback,
                total: AtomicU64::new(0),
                done: AtomicU64::new(0),
                error: Mutex::new(None),
            };
            let trained = py.detach(|| bas_trainer::train(samples, &cfg, &p));
            if let Some(e) = p.error.lock().ok().and_then(|mut s| s.take()) {
                return Err(e);
            }
            trained
        }
        None => py.detach(|| bas_trainer::train(samples, &cfg, &bas_trainer::progress::Silent)),
    }
    .map_err(py_err)?;
    let report = serde_json::json!({
        "report": trained.report,
        "warnings": trained.report.warnings(),
    });
    Ok((PyBytes::new(py, &trained.blob), report.to_string()))
}

/// The native module `bas._bas`.
#[pymodule]
fn _bas(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<PyPolicy>()?;
    m.add_class::<PyProblem>()?;
    m.add_class::<PyLogged>()?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add("BasError", py.get_type::<BasError>())?;
    m.add("SpecError", py.get_type::<SpecError>())?;
    m.add("DataError", py.get_type::<DataError>())?;
    m.add("BlobError", py.get_type::<BlobError>())?;
    m.add("DecideError", py.get_type::<DecideError>())?;
    Ok(())
}
