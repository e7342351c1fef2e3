//! From samples to a policy blob: the one entry point the CLI, the experiments and the
//! end-to-end tests use.

use std::fmt;
use std::str::FromStr;

use bas_runtime::{ActionSpace, BasisSpec, MathKernel, Policy, PolicySpec, RbfKernel};
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};

use crate::dataset::{self, Template};
use crate::error::{Result, TrainError};
use crate::expand::expand;
use crate::fqi::{self, FqiConfig, FqiReport, TreeData};
use crate::lspi::{self, LspiConfig, LspiReport};
use crate::presets::{template, ControllerChoice};
use crate::samples::{ActionSet, Samples};
use crate::trees::ExtraTreesParams;

/// The learning algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algo {
    /// Least-Squares Policy Iteration.
    Lspi,
    /// Fitted Q-Iteration with least-squares regression.
    Fqi,
    /// Fitted Q-Iteration with Extra-Trees.
    FqiTrees,
}

impl FromStr for Algo {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "lspi" => Ok(Algo::Lspi),
            "fqi" => Ok(Algo::Fqi),
            "fqi-trees" => Ok(Algo::FqiTrees),
            _ => Err(TrainError::Config(format!(
                "unknown algorithm '{s}' (expected lspi, fqi or fqi-trees)"
            ))),
        }
    }
}

impl fmt::Display for Algo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Algo::Lspi => "lspi",
            Algo::Fqi => "fqi",
            Algo::FqiTrees => "fqi-trees",
        })
    }
}

/// Everything that decides what is learned.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// The plant.
    pub domain: Domain,
    /// Plant settings (noise, period).
    pub plant: PlantConfig,
    /// The algorithm.
    pub algo: Algo,
    /// The controller.
    pub controller: ControllerChoice,
    /// Resolution of each action variable (BAS, AAM; also the blob's nominal
    /// resolution for the others).
    pub bits: u8,
    /// Math kernel of the basis functions.
    pub kernel: MathKernel,
    /// Discount; `None` takes the plant's.
    pub gamma: Option<f64>,
    /// LSPI settings.
    pub lspi: LspiConfig,
    /// FQI settings.
    pub fqi: FqiConfig,
    /// Extra-Trees settings.
    pub trees: ExtraTreesParams,
    /// Seed of every random choice in learning (tree building).
    pub seed: u64,
    /// Learn from the samples and their mirror images
    /// ([`Samples::with_mirror_images`]); only for a mirror-symmetric plant.
    pub mirror: bool,
    /// Replaces the radial function and the width `sigma` of the preset RBF grid (the
    /// grid itself stays); `None` keeps the preset's. Only for a preset RBF basis.
    pub rbf: Option<(RbfKernel, f32)>,
}

impl TrainConfig {
    /// The paper's settings for `domain` with `controller` learned by `algo`.
    pub fn new(domain: Domain, algo: Algo, controller: ControllerChoice) -> Self {
        TrainConfig {
            domain,
            plant: PlantConfig::default(),
            algo,
            controller,
            bits: 8,
            kernel: MathKernel::Exact,
            gamma: None,
            lspi: LspiConfig::default(),
            fqi: FqiConfig::default(),
            trees: ExtraTreesParams::default(),
            seed: 0,
            mirror: false,
            rbf: None,
        }
    }

    /// Refuses [`mirror`](Self::mirror) for a plant that is not mirror-symmetric.
    pub fn check_mirror(&self, plant: &dyn Plant) -> Result<()> {
        if self.mirror && !plant.mirror_symmetric() {
            return Err(TrainError::Config(format!(
                "--mirror: {} is not symmetric under negating state and action",
                self.domain
            )));
        }
        Ok(())
    }

    /// The plant this configuration trains for.
    pub fn build_plant(&self) -> Result<Box<dyn Plant>> {
        Ok(build(self.domain, &self.plant)?)
    }

    /// The preset architecture: the domain's linear basis for LSPI and FQI, trees for
    /// FQI with Extra-Trees (on any domain).
    pub fn template(&self, plant: &dyn Plant) -> Result<Template> {
        let mut spec = template(self.domain, plant, self.controller, self.bits, self.kernel)?;
        if let Some(g) = self.gamma {
            if !(0.0..=1.0).contains(&g) {
                return Err(TrainError::Config(format!(
                    "--gamma {g}: must be in [0, 1]"
                )));
            }
            spec.discount = g as f32;
        }
        if let Some((k, s)) = self.rbf {
            match &mut spec.basis {
                BasisSpec::Rbf { kernel, sigma, .. } if s.is_finite() && s > 0.0 => {
                    *kernel = k;
                    *sigma = s;
                }
                BasisSpec::Rbf { .. } => {
                    return Err(TrainError::Config(format!(
                        "RBF sigma {s}: must be a positive number"
                    )))
                }
                _ => {
                    return Err(TrainError::Config(format!(
                        "an RBF kernel was given, but the {} preset's basis is not an RBF grid",
                        self.domain
                    )))
                }
            }
        }
        let inputs = spec.normalise.len() as u8;
        match (self.algo, &spec.basis) {
            (Algo::FqiTrees, BasisSpec::Trees { .. }) => {}
            (Algo::FqiTrees, _) => {
                spec.basis = BasisSpec::Trees {
                    inputs,
                    trees_per_block: 1,
                    roots: vec![],
                    nodes: vec![],
                };
            }
            (_, BasisSpec::Trees { .. }) => {
                // No linear preset in the paper for the car: a 5-level Gaussian grid.
                spec.basis = BasisSpec::Rbf {
                    constant: true,
                    kernel: RbfKernel::Gaussian,
                    sigma: 0.35,
                    levels: vec![vec![-1.0, -0.5, 0.0, 0.5, 1.0]; inputs as usize],
                };
            }
            _ => {}
        }
        Template::new(spec)
    }

    /// Random training actions drawn uniformly from the controller's action set.
    pub fn action_set(&self, plant: &dyn Plant) -> Result<ActionSet> {
        let t = self.template(plant)?;
        Ok(action_set_of(&t.spec))
    }

    /// The discount learning uses.
    pub fn discount(&self, plant: &dyn Plant) -> f64 {
        self.gamma.unwrap_or_else(|| plant.discount())
    }
}

/// The action set of a policy's controller.
pub fn action_set_of(spec: &PolicySpec) -> ActionSet {
    match &spec.controller {
        bas_runtime::ControllerSpec::Discrete { actions } => ActionSet::Listed(
            actions
                .iter()
                .map(|a| a.iter().map(|&x| x as f64).collect())
                .collect(),
        ),
        bas_runtime::ControllerSpec::Exhaustive { per_dim } => ActionSet::Grid {
            vars: spec
                .actions
                .iter()
                .map(|a| (a.lo as f64, a.hi as f64, *per_dim as u32))
                .collect(),
        },
        _ => ActionSet::Grid {
            vars: spec
                .actions
                .iter()
                .map(|a| (a.lo as f64, a.hi as f64, 1u32 << a.bits))
                .collect(),
        },
    }
}

/// What learning did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct TrainReport {
    /// Environment transitions used (mirror images included).
    pub transitions: usize,
    /// Learning samples (binary samples for BAS).
    pub learning_samples: usize,
    /// LSPI's report, if LSPI ran.
    pub lspi: Option<LspiReport>,
    /// FQI's report, if FQI ran.
    pub fqi: Option<FqiReport>,
}

impl TrainReport {
    /// All warnings.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if let Some(l) = &self.lspi {
            w.extend(l.warnings.iter().cloned());
        }
        if let Some(f) = &self.fqi {
            w.extend(f.warnings.iter().cloned());
        }
        w
    }
}

/// A trained policy.
#[derive(Clone, Debug)]
pub struct Trained {
    /// Its description.
    pub spec: PolicySpec,
    /// Its blob.
    pub blob: Vec<u8>,
    /// What learning did.
    pub report: TrainReport,
}

impl Trained {
    /// The runtime's view of the blob.
    pub fn policy(&self) -> Result<Policy<'_>> {
        Ok(Policy::new_checked(&self.blob)?)
    }
}

/// Learns a policy from `samples` as `cfg` says.
pub fn train(
    samples: &Samples,
    cfg: &TrainConfig,
    progress: &indicatif::ProgressBar,
) -> Result<Trained> {
    samples.validate()?;
    let plant = cfg.build_plant()?;
    if samples.state_dim != plant.state_dim() || samples.action_dim != plant.action_dim() {
        return Err(TrainError::Samples(format!(
            "samples have {} state and {} action variables; {} has {} and {}",
            samples.state_dim,
            samples.action_dim,
            cfg.domain,
            plant.state_dim(),
            plant.action_dim()
        )));
    }
    let mirrored;
    let samples = if cfg.mirror {
        cfg.check_mirror(plant.as_ref())?;
        mirrored = samples.with_mirror_images();
        &mirrored
    } else {
        samples
    };
    let t = cfg.template(plant.as_ref())?;
    let gamma = cfg.discount(plant.as_ref());
    let mut report = TrainReport {
        transitions: samples.rows.len(),
        ..TrainReport::default()
    };
    let policy = t.policy();
    let spaces: Vec<ActionSpace<'_>> = policy.actions().to_vec();
    let spec = match cfg.algo {
        Algo::Lspi | Algo::Fqi => {
            let data = match cfg.controller {
                ControllerChoice::Bas => dataset::bas(&expand(samples, &spaces, gamma), &t),
                ControllerChoice::Discrete(_) => dataset::discrete(samples, &t, gamma)?,
                ControllerChoice::Exhaustive(_) => dataset::exhaustive(samples, &t, gamma),
                ControllerChoice::Aam => dataset::aam(samples, &t, gamma),
            };
            report.learning_samples = data.len();
            let w = if cfg.algo == Algo::Lspi {
                let (w, r) = lspi::lspi(&data, &t, &cfg.lspi, progress)?;
                report.lspi = Some(r);
                w
            } else {
                let (w, r) = fqi::fqi_least_squares(&data, &t, &cfg.fqi, progress)?;
                report.fqi = Some(r);
                w
            };
            PolicySpec {
                weights: w,
                ..t.spec.clone()
            }
        }
        Algo::FqiTrees => {
            let data = match cfg.controller {
                ControllerChoice::Bas => {
                    TreeData::from_binary(&expand(samples, &spaces, gamma), &t)
                }
                ControllerChoice::Discrete(_) => TreeData::from_discrete(samples, &t, gamma)?,
                other => {
                    return Err(TrainError::Config(format!(
                        "fqi-trees supports the bas and discrete:M controllers, not {other}"
                    )))
                }
            };
            report.learning_samples = data.block.len();
            let (spec, r) = fqi::fqi_trees(&data, &t, &cfg.fqi, &cfg.trees, cfg.seed, progress)?;
            report.fqi = Some(r);
            spec
        }
    };
    let blob = spec.to_blob()?;
    Ok(Trained { spec, blob, report })
}

/// Collects the paper's random episodes for `cfg` and trains on them.
pub fn train_random(
    cfg: &TrainConfig,
    episodes: usize,
    seed: u64,
    progress: &indicatif::ProgressBar,
) -> Result<Trained> {
    if episodes == 0 {
        return Err(TrainError::Config("--episodes must be at least 1".into()));
    }
    let plant = cfg.build_plant()?;
    let set = cfg.action_set(plant.as_ref())?;
    let samples = crate::samples::collect(plant.as_ref(), episodes, &set, seed);
    train(&samples, cfg, progress)
}
