//! The problem spec: the one description of a learning problem.
//!
//! A [`Problem`] names the state and action variables with their bounds, the discount,
//! the approximation architecture, the learner and the controller. It is read from a TOML
//! file ([`Problem::from_toml`], unknown keys refused, every error naming the file, the
//! key and what was expected), built in Rust, or taken from the paper's three problems
//! ([`Problem::paper`], shipped as `bas-trainer/specs/*.toml`). Training always goes
//! through [`Problem::template`]: the paper's presets are three uses of it.

mod load;

use std::collections::BTreeMap;

use bas_runtime::{
    ActionSpec, BasisSpec, ControllerSpec, MathKernel, PolicySpec, RbfKernel, SkewSpec,
};
use firmware_sim::plants::{Domain, Plant};
use serde::{Deserialize, Serialize};

use crate::dataset::Template;
use crate::fqi::FqiConfig;
use crate::lspi::LspiConfig;
use crate::presets::{axes_actions, grid_actions, ControllerChoice};
use crate::trees::ExtraTreesParams;

pub use load::SpecError;

/// Most state variables a problem may declare: the runtime's limit.
pub const MAX_STATES: usize = bas_runtime::MAX_STATE_DIM;
/// Most action variables a problem may declare: the runtime's limit.
pub const MAX_ACTIONS: usize = bas_runtime::MAX_ACTION_VARS;
/// Column names a variable may not take: the transitions CSV uses them.
pub const RESERVED_NAMES: [&str; 7] = [
    "episode",
    "step",
    "reward",
    "terminated",
    "truncated",
    "terminal",
    "info",
];

/// A learning problem: variables, discount, architecture, learner and controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Problem {
    /// The problem's name, written into the blob (at most 32 bytes).
    pub name: String,
    /// Discount factor in `[0, 1]`.
    pub discount: f64,
    /// The controller: `bas`, `bas-seq`, `bas-levels`, `discrete:M`, `axes`, `exhaustive:K` or
    /// `aam`.
    pub controller: ControllerChoice,
    /// The state variables, in the order of the policy's input.
    pub states: Vec<StateVar>,
    /// The action variables (1 to 4).
    pub actions: Vec<ActionVar>,
    /// The approximation architecture.
    pub architecture: Architecture,
    /// The learner and its settings.
    pub learner: Learner,
    /// What the deployed blob must fit (optional; `[deploy]`).
    #[serde(default, skip_serializing_if = "Deploy::is_unset")]
    pub deploy: Deploy,
}

/// The target the blob is written for: `[deploy]` in a spec, every key optional. Without
/// it a policy must fit [`crate::deploy::DEFAULT_BLOB_BYTES`] and decide within
/// [`crate::deploy::DEFAULT_CYCLES`] (an STM32F407 every millisecond); a spec opts out with
/// `max_blob_bytes = "unbounded"` and `max_cycles = "unbounded"`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Deploy {
    /// A listed part ([`crate::deploy::PARTS`]): its flash (less
    /// [`crate::deploy::FIRMWARE_FLASH_BYTES`] for the firmware) is the blob's budget and
    /// its clock the cycles', unless the keys below say otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// Largest blob training may write, in bytes (flash set aside for the policy), or
    /// `"unbounded"`. `fqi-trees` grows its trees within it (a leaf cap per tree, from the
    /// bytes a leaf costs); any learner fails, saying by how much, rather than write more.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_blob_bytes: Option<Limit>,
    /// Core clock in Hz (default: the part's, or 168 MHz).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_hz: Option<u64>,
    /// Seconds between decisions (default 0.001): with the clock, the cycle budget.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// Most cycles a complete decision may take on the Cortex-M4F cost model, or
    /// `"unbounded"` (default: `clock_hz x period`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_cycles: Option<Limit>,
    /// How a trees architecture is stored: `compact` (format 2: about 3.5 bytes a
    /// node) or `wide` (format 1: 12). Default: `compact` under a blob budget, `wide` when
    /// it is unbounded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tree_encoding: Option<TreeEncoding>,
}

/// A `[deploy]` limit: a number, or `"unbounded"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// At most this many.
    At(u64),
    /// No limit.
    Unbounded,
}

impl Serialize for Limit {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Limit::At(n) => s.serialize_u64(*n),
            Limit::Unbounded => s.serialize_str("unbounded"),
        }
    }
}

impl<'de> Deserialize<'de> for Limit {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Limit;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a positive integer or \"unbounded\"")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Limit, E> {
                Ok(Limit::At(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Limit, E> {
                u64::try_from(v)
                    .map(Limit::At)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Limit, E> {
                if v == "unbounded" {
                    Ok(Limit::Unbounded)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

impl Deploy {
    fn is_unset(&self) -> bool {
        *self == Deploy::default()
    }

    /// The part named, if any (checked by [`Problem::check`]).
    pub fn part(&self) -> Option<&'static crate::deploy::Part> {
        self.part.as_deref().and_then(crate::deploy::part)
    }

    /// The largest blob training may write; `None` when unbounded.
    pub fn blob_budget(&self) -> Option<usize> {
        match self.max_blob_bytes {
            Some(Limit::Unbounded) => None,
            Some(Limit::At(n)) => Some(usize::try_from(n).unwrap_or(usize::MAX)),
            None => Some(self.part().map_or(crate::deploy::DEFAULT_BLOB_BYTES, |p| {
                p.flash_bytes - crate::deploy::FIRMWARE_FLASH_BYTES
            })),
        }
    }

    /// Seconds between decisions.
    pub fn period(&self) -> f64 {
        self.period.unwrap_or(crate::deploy::DEFAULT_PERIOD_S)
    }

    /// The most cycles a complete decision may take; `None` when unbounded.
    pub fn cycle_budget(&self) -> Option<u64> {
        match self.max_cycles {
            Some(Limit::Unbounded) => None,
            Some(Limit::At(n)) => Some(n),
            None => {
                let clock = self
                    .clock_hz
                    .or(self.part().map(|p| p.clock_hz))
                    .unwrap_or(crate::deploy::DEFAULT_CLOCK_HZ);
                Some((clock as f64 * self.period()).floor() as u64)
            }
        }
    }

    /// The tree encoding these settings choose.
    pub fn tree_encoding(&self) -> TreeEncoding {
        self.tree_encoding
            .unwrap_or(if self.blob_budget().is_some() {
                TreeEncoding::Compact
            } else {
                TreeEncoding::Wide
            })
    }

    /// The settings' own checks; the error names the key.
    fn check(&self) -> Result<(), SettingError> {
        if let Some(name) = &self.part {
            if self.part().is_none() {
                let names: Vec<&str> = crate::deploy::PARTS.iter().map(|p| p.name).collect();
                return Err(SettingError::new(
                    "deploy.part",
                    name,
                    format!("one of {}", names.join(", ")),
                ));
            }
        }
        if self.max_blob_bytes == Some(Limit::At(0)) {
            return Err(SettingError::new(
                "deploy.max_blob_bytes",
                0,
                "a positive number of bytes or \"unbounded\"",
            ));
        }
        if self.max_cycles == Some(Limit::At(0)) {
            return Err(SettingError::new(
                "deploy.max_cycles",
                0,
                "a positive number of cycles or \"unbounded\"",
            ));
        }
        if self.clock_hz == Some(0) {
            return Err(SettingError::new(
                "deploy.clock_hz",
                0,
                "a positive clock in Hz",
            ));
        }
        if let Some(p) = self.period {
            if !(p.is_finite() && p > 0.0) {
                return Err(SettingError::new(
                    "deploy.period",
                    p,
                    "a positive number of seconds",
                ));
            }
        }
        Ok(())
    }
}

/// How tree ensembles are written into the blob.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TreeEncoding {
    /// Format 1's 12-byte nodes with `f32` thresholds and leaves.
    Wide,
    /// Format 2's compact trees: `u16` threshold codes on per-input grids, `u16` leaf
    /// codes, `u16` child indices where they fit. Training fits on those grids.
    Compact,
    /// Compact trees with `f32` leaves (4 bytes a leaf instead of 2).
    CompactF32Leaves,
}

/// One state variable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateVar {
    /// Its name (a CSV column; the next state's column is `next_<name>`).
    pub name: String,
    /// Its unit, for people.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
    /// `[low, high]`: where the data should lie. The basis maps this range onto
    /// `[-1, 1]` unless `scale` is given.
    pub bounds: [f64; 2],
    /// The basis divides the variable, less the bounds' centre, by this instead of the
    /// bounds' half-width.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
}

/// One action variable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionVar {
    /// Its name (a CSV column).
    pub name: String,
    /// Its unit, for people.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
    /// `[low, high]`: the actuator's range, which the action grid spans.
    pub range: [f64; 2],
    /// Resolution in bits: `2^bits` grid values.
    pub bits: u8,
    /// How the grid is spaced (`{ kind = "linear" }` by default).
    #[serde(default = "linear", skip_serializing_if = "is_linear")]
    pub skew: SkewSpec,
}

fn linear() -> SkewSpec {
    SkewSpec::Linear
}

fn is_linear(s: &SkewSpec) -> bool {
    *s == SkewSpec::Linear
}

/// The approximation architecture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Architecture {
    /// A grid of radial functions over the inputs (states, then the actions a searching
    /// controller adds), one weight per centre and block.
    Rbf {
        /// Implementation of `exp` and `sqrt`: `exact` (libm) or `fast`.
        #[serde(default)]
        math: MathKernel,
        /// The radial function: `distance` or `gaussian`.
        kernel: RbfKernel,
        /// The width, in normalised units.
        sigma: f32,
        /// Whether a constant feature leads.
        #[serde(default = "default_constant")]
        constant: bool,
        /// The levels of the grid, in normalised units (-1 and 1 are an input's bounds).
        levels: Levels,
    },
    /// Monomials of the normalised inputs.
    Polynomial {
        /// Every monomial of total degree up to this (give this or `terms`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        degree: Option<u8>,
        /// The monomials as exponent lists, one exponent per input (give this or
        /// `degree`). A discrete controller keeps the monomials of the states alone.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        terms: Option<Vec<Vec<u8>>>,
    },
    /// Extra-Trees ensembles, one per block; learned by `fqi-trees` only.
    Trees {
        /// Trees per block.
        #[serde(default = "default_trees")]
        trees: usize,
        /// Smallest node that is split.
        #[serde(default = "default_n_min")]
        n_min: usize,
        /// Candidate splits per node (default: the number of inputs).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        k: Option<usize>,
        /// Deepest tree, in nodes (default and most: the runtime's limit).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max_depth: Option<usize>,
        /// Most leaves per tree; trees are then grown best first (default: no bound;
        /// `[deploy] max_blob_bytes` sets one).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        max_leaves: Option<usize>,
    },
}

// The defaults of the keys above, named by key: serde takes a function's path.
fn default_constant() -> bool {
    true
}
fn default_trees() -> usize {
    50
}
fn default_n_min() -> usize {
    2
}

/// The levels of an RBF grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "a level count for every input, or a table of input name = count or list of levels"
)]
pub enum Levels {
    /// This many evenly spaced levels from -1 to 1 on every input.
    Count(u8),
    /// Per input, by name; inputs not named take 3 levels.
    PerInput(BTreeMap<String, InputLevels>),
}

/// The levels of one input of an RBF grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "a level count or a list of levels")]
pub enum InputLevels {
    /// This many evenly spaced levels from -1 to 1 (one level: 0).
    Count(u8),
    /// These levels, in normalised units.
    At(Vec<f32>),
}

impl InputLevels {
    /// The levels as positions.
    pub fn positions(&self) -> Vec<f32> {
        match self {
            InputLevels::Count(1) => vec![0.0],
            InputLevels::Count(n) => {
                let n = *n as usize;
                (0..n)
                    .map(|k| {
                        if 2 * k + 1 == n {
                            0.0
                        } else {
                            (-1.0 + 2.0 * k as f64 / (n - 1) as f64) as f32
                        }
                    })
                    .collect()
            }
            InputLevels::At(v) => v.clone(),
        }
    }
}

/// The learner and its settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Learner {
    /// Least-Squares Policy Iteration over a linear architecture.
    Lspi(LspiConfig),
    /// Fitted Q-Iteration with least-squares regression over a linear architecture.
    Fqi(FqiConfig),
    /// Fitted Q-Iteration with Extra-Trees (the architecture is `trees`).
    FqiTrees(FqiTreesConfig),
}

/// Settings of FQI with Extra-Trees (the trees' own are the architecture's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FqiTreesConfig {
    /// Most iterations.
    pub iterations: usize,
    /// Stop when no target moves by more than `tolerance * (1 + max |target|)`.
    pub tolerance: f64,
    /// With `controller = "bas-levels"`: within each iteration, refit the search levels
    /// from the deepest up, each from the level below it as just refitted, so that an
    /// iteration carries value back by a whole environment step instead of one binary
    /// decision (default `true`; `false` fits every level from the last iteration).
    /// Only for `bas-levels`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backward: Option<bool>,
    /// Double estimator (as double Q-learning): each half of every block's trees picks
    /// the best next choice and the other half values it, and the target takes the mean
    /// of the two, which removes the upward bias of a maximum over noisy estimates
    /// (default `false`; needs at least 2 trees).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub double: bool,
    /// With a backward sweep: inside the search, give every sample a target for each
    /// choice (the next point of each is known without the plant), and fit each level
    /// as a forest of the choices' mean plus one of each choice's deviation from it, so
    /// that the gap between choices is fitted directly (default `false`; doubles the
    /// trees per block).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub siblings: bool,
    /// With `bas`, `bas-levels` or `bas-seq`: learn one forest over the state and the action, each
    /// target taking the best action on the search's grid, then fit the search's blocks
    /// to that forest's values, every choice valued by the best grid action it can still
    /// reach (`bas_trainer::distill`; default `false`; at most 4,096 grid actions). With
    /// `double`, that forest is two of half the trees each, each picking the best grid
    /// action for the other to value.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub distill: bool,
}

impl Default for FqiTreesConfig {
    fn default() -> Self {
        let f = FqiConfig::default();
        FqiTreesConfig {
            iterations: f.iterations,
            tolerance: f.tolerance,
            backward: None,
            double: false,
            siblings: false,
            distill: false,
        }
    }
}

/// The learning algorithms, by name: `lspi`, `fqi`, `fqi-trees`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LearnerKind {
    /// Least-Squares Policy Iteration.
    Lspi,
    /// Fitted Q-Iteration with least-squares regression.
    Fqi,
    /// Fitted Q-Iteration with Extra-Trees.
    FqiTrees,
}

impl LearnerKind {
    /// The name used in specs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LearnerKind::Lspi => "lspi",
            LearnerKind::Fqi => "fqi",
            LearnerKind::FqiTrees => "fqi-trees",
        }
    }
}

impl std::fmt::Display for LearnerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for LearnerKind {
    type Err = SettingError;
    fn from_str(s: &str) -> Result<Self, SettingError> {
        match s {
            "lspi" => Ok(LearnerKind::Lspi),
            "fqi" => Ok(LearnerKind::Fqi),
            "fqi-trees" => Ok(LearnerKind::FqiTrees),
            _ => Err(SettingError::new(
                "learner.kind",
                s,
                "lspi, fqi or fqi-trees",
            )),
        }
    }
}

impl Learner {
    /// Which algorithm this is.
    pub fn kind(&self) -> LearnerKind {
        match self {
            Learner::Lspi(_) => LearnerKind::Lspi,
            Learner::Fqi(_) => LearnerKind::Fqi,
            Learner::FqiTrees(_) => LearnerKind::FqiTrees,
        }
    }

    /// `algo` with its default settings.
    pub fn default_for(algo: LearnerKind) -> Learner {
        match algo {
            LearnerKind::Lspi => Learner::Lspi(LspiConfig::default()),
            LearnerKind::Fqi => Learner::Fqi(FqiConfig::default()),
            LearnerKind::FqiTrees => Learner::FqiTrees(FqiTreesConfig::default()),
        }
    }

    /// The iteration cap.
    pub fn iterations(&self) -> usize {
        match self {
            Learner::Lspi(c) => c.max_iterations,
            Learner::Fqi(c) => c.iterations,
            Learner::FqiTrees(c) => c.iterations,
        }
    }

    /// Sets the iteration cap.
    pub fn set_iterations(&mut self, n: usize) {
        match self {
            Learner::Lspi(c) => c.max_iterations = n,
            Learner::Fqi(c) => c.iterations = n,
            Learner::FqiTrees(c) => c.iterations = n,
        }
    }

    /// Sets the ridge of the least-squares learners (trees have none).
    pub fn set_ridge(&mut self, ridge: f64) {
        match self {
            Learner::Lspi(c) => c.ridge_per_sample = ridge,
            Learner::Fqi(c) => c.ridge_per_sample = ridge,
            Learner::FqiTrees(_) => {}
        }
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<(), SettingError> {
        let (iterations, tolerance, ridge) = match self {
            Learner::Lspi(c) => (c.max_iterations, c.tolerance, Some(c.ridge_per_sample)),
            Learner::Fqi(c) => (c.iterations, c.tolerance, Some(c.ridge_per_sample)),
            Learner::FqiTrees(c) => (c.iterations, c.tolerance, None),
        };
        if iterations == 0 {
            return Err(SettingError::new("learner.iterations", 0, "at least 1"));
        }
        if !(tolerance.is_finite() && tolerance >= 0.0) {
            return Err(SettingError::new(
                "learner.tolerance",
                tolerance,
                "a finite number >= 0",
            ));
        }
        if let Some(r) = ridge {
            if !(r.is_finite() && r >= 0.0) {
                return Err(SettingError::new(
                    "learner.ridge",
                    r,
                    "a finite number >= 0",
                ));
            }
        }
        Ok(())
    }
}

/// A setting with an impossible value: which setting, the value, what it must be.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{setting} = {value}: expected {expected}")]
pub struct SettingError {
    /// The setting, as a spec key (`learner.iterations`, `actions[0].bits`).
    pub setting: String,
    /// The value given.
    pub value: String,
    /// What it must be.
    pub expected: String,
}

impl SettingError {
    /// `setting` cannot be `value`; it must be `expected`.
    pub fn new(
        setting: impl Into<String>,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        SettingError {
            setting: setting.into(),
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

impl Problem {
    /// The paper's problem for `domain`, from its spec file in `bas-trainer/specs/`.
    pub fn paper(domain: Domain) -> Problem {
        let (file, text) = paper_spec(domain);
        // The shipped files are tested to load (tests/it/paper_specs.rs).
        Problem::from_toml(text, file)
            .unwrap_or_else(|e| unreachable!("shipped spec {file} does not load: {e}"))
    }

    /// Reads a problem from TOML text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Problem, SpecError> {
        load::from_toml(text, file)
    }

    /// Reads a problem from a TOML file.
    pub fn load(path: &std::path::Path) -> crate::Result<Problem> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::TrainError::io(path, e))?;
        Ok(Problem::from_toml(&text, &path.display().to_string())?)
    }

    /// The problem as TOML, which [`from_toml`](Self::from_toml) reads back equal.
    pub fn to_toml(&self) -> String {
        // Every field is a plain value, string, array or table: serialising cannot fail.
        toml::to_string_pretty(self)
            .unwrap_or_else(|e| unreachable!("a problem always serialises: {e}"))
    }

    /// Names of the basis inputs: the states, then (for a searching controller) the
    /// actions.
    pub fn input_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.states.iter().map(|s| s.name.as_str()).collect();
        if self.searches_actions() {
            names.extend(self.actions.iter().map(|a| a.name.as_str()));
        }
        names
    }

    /// Whether the controller's basis sees the actions (all but `discrete:M` and `axes`).
    pub fn searches_actions(&self) -> bool {
        !matches!(
            self.controller,
            ControllerChoice::Discrete(_) | ControllerChoice::Axes
        )
    }

    /// Every check a spec gets when it loads: names, bounds, limits of the runtime, and
    /// that the learner can learn the architecture for the controller. The error names
    /// the key.
    pub fn check(&self) -> Result<(), SettingError> {
        self.check_variables()?;
        self.learner.check()?;
        self.check_architecture()?;
        self.deploy.check()?;
        if let (Some(e), false) = (
            self.deploy.tree_encoding,
            matches!(self.architecture, Architecture::Trees { .. }),
        ) {
            return Err(SettingError::new(
                "deploy.tree_encoding",
                format!("{e:?}").to_lowercase(),
                format!(
                    "no tree encoding: {}'s architecture is {}",
                    self.name,
                    self.architecture_name()
                ),
            ));
        }
        // Whatever else the runtime refuses (its own limits) is refused here, by the
        // runtime's own validation of the empty policy.
        let refused = match self.template_spec().and_then(Template::new) {
            Ok(_) => return Ok(()),
            Err(e) => e,
        };
        let skewed = self.actions.iter().position(|a| !is_linear(&a.skew));
        Err(match (&refused, skewed) {
            (crate::TrainError::Policy(bas_runtime::LoadError::Skew), Some(i)) => {
                SettingError::new(
                    format!("actions[{i}].skew"),
                    format!("{:?}", self.actions[i].skew),
                    "a finite, monotone skew (a table spans the range)",
                )
            }
            _ => SettingError::new(
                "architecture",
                self.architecture_name(),
                format!("an architecture the runtime accepts ({refused})"),
            ),
        })
    }

    fn architecture_name(&self) -> &'static str {
        match self.architecture {
            Architecture::Rbf { .. } => "rbf",
            Architecture::Polynomial { .. } => "polynomial",
            Architecture::Trees { .. } => "trees",
        }
    }

    fn check_variables(&self) -> Result<(), SettingError> {
        if self.name.is_empty() || self.name.len() > bas_runtime::MAX_DOMAIN_LEN {
            return Err(SettingError::new(
                "name",
                format!("\"{}\"", self.name),
                format!("1 to {} bytes", bas_runtime::MAX_DOMAIN_LEN),
            ));
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return Err(SettingError::new(
                "discount",
                self.discount,
                "a number in [0, 1]",
            ));
        }
        if self.states.is_empty() || self.states.len() > MAX_STATES {
            return Err(SettingError::new(
                "states",
                format!("{} variables", self.states.len()),
                format!("1 to {MAX_STATES} state variables (the runtime's limit)"),
            ));
        }
        if self.actions.is_empty() || self.actions.len() > MAX_ACTIONS {
            return Err(SettingError::new(
                "actions",
                format!("{} variables", self.actions.len()),
                format!("1 to {MAX_ACTIONS} action variables (the runtime's limit)"),
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        let named = self
            .states
            .iter()
            .enumerate()
            .map(|(i, s)| (format!("states[{i}]"), &s.name))
            .chain(
                self.actions
                    .iter()
                    .enumerate()
                    .map(|(i, a)| (format!("actions[{i}]"), &a.name)),
            );
        for (key, name) in named {
            let ok = !name.is_empty()
                && name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'.')
                && !name.starts_with("next_")
                && !RESERVED_NAMES.contains(&name.as_str());
            if !ok {
                return Err(SettingError::new(
                    format!("{key}.name"),
                    format!("\"{name}\""),
                    "letters, digits, '_' or '.', not starting with next_, and none of episode, step, reward, terminated, truncated, terminal, info",
                ));
            }
            if !seen.insert(name.as_str()) {
                return Err(SettingError::new(
                    format!("{key}.name"),
                    format!("\"{name}\""),
                    "a name no other variable has",
                ));
            }
        }
        for (i, s) in self.states.iter().enumerate() {
            let [lo, hi] = s.bounds;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SettingError::new(
                    format!("states[{i}].bounds"),
                    format!("[{lo}, {hi}]"),
                    "[low, high], finite, low < high",
                ));
            }
            if let Some(sc) = s.scale {
                if !(sc.is_finite() && sc > 0.0 && (sc as f32) > 0.0) {
                    return Err(SettingError::new(
                        format!("states[{i}].scale"),
                        sc,
                        "a finite number > 0",
                    ));
                }
            }
        }
        for (i, a) in self.actions.iter().enumerate() {
            let [lo, hi] = a.range;
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(SettingError::new(
                    format!("actions[{i}].range"),
                    format!("[{lo}, {hi}]"),
                    "[low, high], finite, low < high",
                ));
            }
            if a.bits == 0 || a.bits > bas_runtime::MAX_BITS {
                return Err(SettingError::new(
                    format!("actions[{i}].bits"),
                    a.bits,
                    format!("1 to {}", bas_runtime::MAX_BITS),
                ));
            }
        }
        Ok(())
    }

    fn check_architecture(&self) -> Result<(), SettingError> {
        let inputs = self.input_names();
        let n = inputs.len();
        if n > bas_runtime::MAX_INPUTS {
            return Err(SettingError::new(
                "architecture",
                format!("{n} inputs"),
                format!(
                    "at most {} basis inputs (the runtime's limit)",
                    bas_runtime::MAX_INPUTS
                ),
            ));
        }
        match (&self.architecture, self.learner.kind()) {
            (Architecture::Trees { .. }, LearnerKind::FqiTrees) => {}
            (Architecture::Trees { .. }, a) => {
                return Err(SettingError::new(
                    "learner.kind",
                    a,
                    "fqi-trees for the trees architecture (lspi and fqi learn kind = \"rbf\" or \"polynomial\")",
                ))
            }
            (_, LearnerKind::FqiTrees) => {
                return Err(SettingError::new(
                    "learner.kind",
                    "fqi-trees",
                    format!(
                        "lspi or fqi for the {} architecture (fqi-trees learns kind = \"trees\")",
                        self.architecture_name()
                    ),
                ))
            }
            _ => {}
        }
        if self.learner.kind() == LearnerKind::FqiTrees
            && !matches!(
                self.controller,
                ControllerChoice::Bas
                    | ControllerChoice::BasSeq
                    | ControllerChoice::BasLevels
                    | ControllerChoice::Discrete(_)
                    | ControllerChoice::Axes
            )
        {
            return Err(SettingError::new(
                "controller",
                self.controller,
                "bas, bas-seq, bas-levels, discrete:M or axes for fqi-trees",
            ));
        }
        if let Learner::FqiTrees(c) = &self.learner {
            if let (Some(b), false) = (c.backward, self.controller == ControllerChoice::BasLevels) {
                return Err(SettingError::new(
                    "learner.backward",
                    b,
                    format!(
                        "unset: a backward sweep needs controller = \"bas-levels\" (this is {})",
                        self.controller
                    ),
                ));
            }
            if c.distill {
                if !matches!(
                    self.controller,
                    ControllerChoice::Bas | ControllerChoice::BasLevels | ControllerChoice::BasSeq
                ) {
                    return Err(SettingError::new(
                        "learner.distill",
                        true,
                        format!(
                            "false unless controller = \"bas\", \"bas-levels\" or \"bas-seq\" (this is {})",
                            self.controller
                        ),
                    ));
                }
                if let Some((key, set)) = [
                    ("learner.backward", c.backward.is_some()),
                    ("learner.siblings", c.siblings),
                ]
                .into_iter()
                .find(|(_, set)| *set)
                {
                    return Err(SettingError::new(
                        key,
                        set,
                        "unset with learner.distill (the blocks are fitted once, to the distilled forest)",
                    ));
                }
            }
            let swept = self.controller == ControllerChoice::BasLevels && c.backward != Some(false);
            if c.siblings && !swept {
                return Err(SettingError::new(
                    "learner.siblings",
                    true,
                    "false unless controller = \"bas-levels\" with the backward sweep",
                ));
            }
            if let (true, Architecture::Trees { trees, .. }) = (c.double, &self.architecture) {
                if *trees < 2 {
                    return Err(SettingError::new(
                        "architecture.trees",
                        trees,
                        "at least 2 for learner.double (each half of the trees values the other's choice)",
                    ));
                }
            }
        }
        match &self.architecture {
            Architecture::Rbf { sigma, levels, .. } => {
                if !(sigma.is_finite() && *sigma > 0.0) {
                    return Err(SettingError::new(
                        "architecture.sigma",
                        sigma,
                        "a finite number > 0",
                    ));
                }
                if let Levels::PerInput(map) = levels {
                    if let Some(k) = map.keys().find(|k| !inputs.contains(&k.as_str())) {
                        return Err(SettingError::new(
                            format!("architecture.levels.{k}"),
                            k,
                            format!("one of the inputs {}", inputs.join(", ")),
                        ));
                    }
                }
                let mut centres = 1usize;
                for name in &inputs {
                    let l = self.levels_of(name);
                    let p = l.positions();
                    let key = match levels {
                        Levels::Count(_) => "architecture.levels".to_string(),
                        Levels::PerInput(_) => format!("architecture.levels.{name}"),
                    };
                    if p.is_empty() || p.iter().any(|x| !x.is_finite()) {
                        return Err(SettingError::new(
                            key,
                            format!("{l:?}"),
                            "at least one level, every level finite",
                        ));
                    }
                    centres = centres.saturating_mul(p.len());
                }
                let limit = bas_runtime::basis::MAX_FEATURES;
                if centres + 1 > limit {
                    return Err(SettingError::new(
                        "architecture.levels",
                        format!("{centres} centres"),
                        format!(
                            "at most {} centres (the runtime's limit of {limit} features)",
                            limit - 1
                        ),
                    ));
                }
            }
            Architecture::Polynomial { degree, terms } => match (degree, terms) {
                (Some(d), None) => {
                    if *d > bas_runtime::basis::MAX_EXPONENT {
                        return Err(SettingError::new(
                            "architecture.degree",
                            d,
                            format!("at most {}", bas_runtime::basis::MAX_EXPONENT),
                        ));
                    }
                }
                (None, Some(t)) => {
                    let full = self.states.len() + self.actions.len();
                    for (i, row) in t.iter().enumerate() {
                        if row.len() != full {
                            return Err(SettingError::new(
                                format!("architecture.terms[{i}]"),
                                format!("{row:?}"),
                                format!("{full} exponents, one per state and action variable"),
                            ));
                        }
                        if let Some(e) = row.iter().find(|&&e| e > bas_runtime::basis::MAX_EXPONENT)
                        {
                            return Err(SettingError::new(
                                format!("architecture.terms[{i}]"),
                                e,
                                format!(
                                    "exponents of at most {}",
                                    bas_runtime::basis::MAX_EXPONENT
                                ),
                            ));
                        }
                    }
                    if self.poly_terms().is_empty() {
                        return Err(SettingError::new(
                            "architecture.terms",
                            "[]",
                            "at least one term (for this controller)",
                        ));
                    }
                }
                _ => {
                    return Err(SettingError::new(
                        "architecture",
                        "polynomial",
                        "either degree or terms",
                    ))
                }
            },
            Architecture::Trees {
                trees,
                n_min,
                k,
                max_depth,
                max_leaves,
            } => {
                if *max_leaves == Some(0) {
                    return Err(SettingError::new(
                        "architecture.max_leaves",
                        0,
                        "at least 1",
                    ));
                }
                if *trees == 0 || *trees > u16::MAX as usize {
                    return Err(SettingError::new("architecture.trees", trees, "1 to 65535"));
                }
                if *n_min < 2 {
                    return Err(SettingError::new("architecture.n_min", n_min, "at least 2"));
                }
                if let Some(k) = k {
                    if *k == 0 || *k > n {
                        return Err(SettingError::new(
                            "architecture.k",
                            k,
                            format!("1 to {n} (the number of inputs)"),
                        ));
                    }
                }
                if let Some(d) = max_depth {
                    if *d == 0 || *d > crate::trees::MAX_DEPTH {
                        return Err(SettingError::new(
                            "architecture.max_depth",
                            d,
                            format!("1 to {} (the runtime's limit)", crate::trees::MAX_DEPTH),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The levels of the RBF input `name` (3 when a per-input table leaves it out).
    fn levels_of(&self, name: &str) -> InputLevels {
        match &self.architecture {
            Architecture::Rbf {
                levels: Levels::Count(n),
                ..
            } => InputLevels::Count(*n),
            Architecture::Rbf {
                levels: Levels::PerInput(m),
                ..
            } => m.get(name).cloned().unwrap_or(InputLevels::Count(3)),
            _ => InputLevels::Count(0),
        }
    }

    /// The polynomial's terms over the basis inputs (a discrete controller keeps the
    /// terms of the states alone).
    fn poly_terms(&self) -> Vec<Vec<u8>> {
        let Architecture::Polynomial { degree, terms } = &self.architecture else {
            return vec![];
        };
        let sd = self.states.len();
        let full = sd + self.actions.len();
        let all: Vec<Vec<u8>> = match (degree, terms) {
            (_, Some(t)) => t.clone(),
            (Some(d), None) => monomials(full, *d),
            (None, None) => vec![],
        };
        if self.searches_actions() {
            all
        } else {
            all.into_iter()
                .filter(|t| t.iter().skip(sd).all(|&e| e == 0))
                .map(|t| t.into_iter().take(sd).collect())
                .collect()
        }
    }

    /// The Extra-Trees settings of a trees architecture.
    pub fn tree_params(&self) -> Option<ExtraTreesParams> {
        match self.architecture {
            Architecture::Trees {
                trees,
                n_min,
                k,
                max_depth,
                max_leaves,
            } => Some(ExtraTreesParams {
                n_trees: trees,
                k,
                n_min,
                max_depth: max_depth.unwrap_or(crate::trees::MAX_DEPTH),
                max_leaves,
            }),
            _ => None,
        }
    }

    /// The math kernel the blob records.
    pub fn math(&self) -> MathKernel {
        match self.architecture {
            Architecture::Rbf { math, .. } => math,
            _ => MathKernel::Exact,
        }
    }

    /// The state variables' names.
    pub fn state_names(&self) -> Vec<&str> {
        self.states.iter().map(|s| s.name.as_str()).collect()
    }

    /// The action variables' names.
    pub fn action_names(&self) -> Vec<&str> {
        self.actions.iter().map(|a| a.name.as_str()).collect()
    }

    /// The policy this problem describes, with placeholder weights, checked by the
    /// runtime: the one place where an architecture becomes a blob layout.
    pub fn template(&self) -> crate::Result<Template> {
        self.check()?;
        Template::new(self.template_spec()?)
    }

    fn template_spec(&self) -> crate::Result<PolicySpec> {
        let actions: Vec<ActionSpec> = self.actions.iter().map(ActionVar::spec).collect();
        let mut normalise: Vec<(f32, f32)> = self
            .states
            .iter()
            .map(|s| {
                let [lo, hi] = s.bounds;
                let centre = 0.5 * (lo + hi);
                (centre as f32, s.scale.unwrap_or(0.5 * (hi - lo)) as f32)
            })
            .collect();
        if self.searches_actions() {
            normalise.extend(self.actions.iter().map(|a| {
                let [lo, hi] = a.range;
                ((0.5 * (lo + hi)) as f32, (0.5 * (hi - lo)) as f32)
            }));
        }
        let inputs = normalise.len();
        let basis = match &self.architecture {
            Architecture::Rbf {
                kernel,
                sigma,
                constant,
                ..
            } => BasisSpec::Rbf {
                constant: *constant,
                kernel: *kernel,
                sigma: *sigma,
                levels: self
                    .input_names()
                    .iter()
                    .map(|n| self.levels_of(n).positions())
                    .collect(),
            },
            Architecture::Polynomial { .. } => BasisSpec::Poly {
                inputs: inputs as u8,
                terms: self.poly_terms(),
            },
            Architecture::Trees { .. } => BasisSpec::Trees {
                inputs: inputs as u8,
                trees_per_block: 1,
                roots: vec![],
                nodes: vec![],
            },
        };
        let bits = actions.iter().map(|a| a.bits).max().unwrap_or(1);
        let controller = match self.controller {
            ControllerChoice::Bas => ControllerSpec::Bas,
            ControllerChoice::BasSeq => ControllerSpec::BasSequential,
            ControllerChoice::BasLevels => ControllerSpec::BasLevels,
            ControllerChoice::Discrete(m) => ControllerSpec::Discrete {
                actions: grid_actions(&actions, m),
            },
            ControllerChoice::Axes => ControllerSpec::Discrete {
                actions: axes_actions(&actions),
            },
            ControllerChoice::Exhaustive(k) => ControllerSpec::Exhaustive { per_dim: k },
            ControllerChoice::Aam => ControllerSpec::Aam {
                factor: 2.0,
                initial_step: 1.0,
                min_step: 1.0,
                max_step: ((1u32 << bits) - 1) as f32 / 2.0,
            },
        };
        Ok(PolicySpec {
            domain: self.name.clone(),
            state_dim: self.states.len() as u8,
            discount: self.discount as f32,
            kernel: self.math(),
            actions,
            normalise,
            basis,
            controller,
            weights: vec![],
        })
    }

    /// Checks that `plant` is the plant this problem describes: the same state names in
    /// the same order, as many actions, each action range inside the plant's.
    pub fn check_plant(&self, plant: &dyn Plant) -> Result<(), SettingError> {
        let names = plant.state_names();
        if names.len() != self.states.len()
            || names.iter().zip(&self.states).any(|(a, b)| *a != b.name)
        {
            return Err(SettingError::new(
                "states",
                self.state_names().join(", "),
                format!("the states of plant {}: {}", plant.name(), names.join(", ")),
            ));
        }
        if plant.action_dim() != self.actions.len() {
            return Err(SettingError::new(
                "actions",
                format!("{} variables", self.actions.len()),
                format!(
                    "the {} action variables of plant {}",
                    plant.action_dim(),
                    plant.name()
                ),
            ));
        }
        for (i, a) in self.actions.iter().enumerate() {
            let (lo, hi) = plant.action_range(i);
            if a.range[0] < lo || a.range[1] > hi {
                return Err(SettingError::new(
                    format!("actions[{i}].range"),
                    format!("[{}, {}]", a.range[0], a.range[1]),
                    format!("inside plant {}'s range [{lo}, {hi}]", plant.name()),
                ));
            }
        }
        Ok(())
    }

    /// Sets every action variable's resolution.
    pub fn set_bits(&mut self, bits: u8) {
        for a in &mut self.actions {
            a.bits = bits;
        }
    }
}

impl ActionVar {
    /// The runtime's description of this variable.
    pub fn spec(&self) -> ActionSpec {
        ActionSpec {
            lo: self.range[0] as f32,
            hi: self.range[1] as f32,
            bits: self.bits,
            skew: self.skew.clone(),
        }
    }
}

/// Every monomial of `n` variables with total degree at most `d`: by degree, then in
/// reverse lexicographic order of the exponents (`1, x, y, x^2, xy, y^2, ...`).
pub fn monomials(n: usize, d: u8) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for total in 0..=d {
        let mut cur = vec![0u8; n];
        compositions(total, 0, &mut cur, &mut out);
    }
    out
}

fn compositions(left: u8, i: usize, cur: &mut Vec<u8>, out: &mut Vec<Vec<u8>>) {
    if i + 1 >= cur.len() {
        if let Some(last) = cur.last_mut() {
            *last = left;
            out.push(cur.clone());
        } else if left == 0 {
            out.push(vec![]);
        }
        return;
    }
    for e in (0..=left).rev() {
        cur[i] = e;
        compositions(left - e, i + 1, cur, out);
    }
    cur[i] = 0;
}

/// The shipped spec file of a paper domain: its name and text.
pub fn paper_spec(domain: Domain) -> (&'static str, &'static str) {
    match domain {
        Domain::Pendulum => (
            "specs/pendulum.toml",
            include_str!("../../specs/pendulum.toml"),
        ),
        Domain::DoubleIntegrator => (
            "specs/double-integrator.toml",
            include_str!("../../specs/double-integrator.toml"),
        ),
        Domain::CarOnHill => (
            "specs/car-on-hill.toml",
            include_str!("../../specs/car-on-hill.toml"),
        ),
        Domain::Bicycle => (
            "specs/bicycle.toml",
            include_str!("../../specs/bicycle.toml"),
        ),
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn monomials_by_degree() {
        assert_eq!(
            monomials(2, 2),
            vec![
                vec![0, 0],
                vec![1, 0],
                vec![0, 1],
                vec![2, 0],
                vec![1, 1],
                vec![0, 2]
            ]
        );
        // C(n + d, d) monomials.
        assert_eq!(monomials(3, 3).len(), 20);
        assert_eq!(monomials(1, 0), vec![vec![0]]);
    }

    #[test]
    fn level_counts_span_minus_one_to_one() {
        assert_eq!(InputLevels::Count(3).positions(), vec![-1.0, 0.0, 1.0]);
        assert_eq!(InputLevels::Count(1).positions(), vec![0.0]);
        assert_eq!(
            InputLevels::Count(5).positions(),
            vec![-1.0, -0.5, 0.0, 0.5, 1.0]
        );
    }
}
