//! From samples to a policy blob: the one entry point the CLI, the experiments and the
//! end-to-end tests use.

use bas_runtime::{ActionSpace, ControllerSpec, Policy, PolicySpec, RbfKernel};
use firmware_sim::plants::{Domain, Plant};

use crate::dataset::{self, Template};
use crate::error::{Result, TrainError};
use crate::expand::{expand, expand_sequential};
use crate::fqi::{self, FqiReport, TreeData};
use crate::lspi::{self, LspiReport};
use crate::presets::ControllerChoice;
use crate::problem::{Architecture, Learner, LearnerKind, Problem, SettingError};
use crate::progress::Progress;
use crate::samples::{ActionSet, Samples};

/// Everything that decides what is learned: the problem, and how its data are used.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    /// The problem: variables, architecture, learner, controller.
    pub problem: Problem,
    /// Seed of every random choice in learning (tree building).
    pub seed: u64,
    /// Learn from the samples and their mirror images
    /// ([`Samples::with_mirror_images`]): only for a plant symmetric under negating state
    /// and action, which the caller vouches for (see [`TrainConfig::check_mirror`]).
    pub mirror: bool,
}

impl TrainConfig {
    /// Learns `problem` with seed 0 and no mirror images.
    pub fn new(problem: Problem) -> Self {
        TrainConfig {
            problem,
            seed: 0,
            mirror: false,
        }
    }

    /// The paper's problem for `domain` (its spec file), with `controller` learned by
    /// `algo`. An algorithm other than the spec's keeps the spec's architecture and takes
    /// the algorithm's default settings; one that cannot learn that architecture (LSPI on
    /// the car's trees, Extra-Trees on the pendulum's grid) is refused, not swapped.
    pub fn paper(domain: Domain, algo: LearnerKind, controller: ControllerChoice) -> Result<Self> {
        let mut problem = Problem::paper(domain);
        if problem.learner.kind() != algo {
            problem.learner = Learner::default_for(algo);
        }
        problem.controller = controller;
        problem.check()?;
        Ok(TrainConfig::new(problem))
    }

    /// Refuses [`mirror`](Self::mirror) for a plant that is not mirror-symmetric.
    pub fn check_mirror(&self, plant: &dyn Plant) -> Result<()> {
        if self.mirror && !plant.mirror_symmetric() {
            return Err(SettingError::new(
                "mirror",
                "true",
                format!(
                    "false: {} is not symmetric under negating state and action",
                    plant.name()
                ),
            )
            .into());
        }
        Ok(())
    }

    /// The architecture: the problem's template.
    pub fn template(&self) -> Result<Template> {
        self.problem.template()
    }

    /// Random training actions drawn uniformly from the controller's action set.
    pub fn action_set(&self) -> Result<ActionSet> {
        let t = self.template()?;
        let set = action_set_of(&t.spec, &t.policy());
        Ok(set)
    }

    /// The discount learning uses.
    pub fn discount(&self) -> f64 {
        self.problem.discount
    }

    /// Replaces the radial function and the width of an RBF architecture.
    pub fn set_rbf(&mut self, kernel: RbfKernel, sigma: f32) -> Result<()> {
        match &mut self.problem.architecture {
            Architecture::Rbf {
                kernel: k,
                sigma: s,
                ..
            } => {
                *k = kernel;
                *s = sigma;
            }
            _ => {
                return Err(SettingError::new(
                    "architecture.kernel",
                    format!("{kernel:?}"),
                    format!(
                        "a setting of an rbf architecture, but {}'s is not one",
                        self.problem.name
                    ),
                )
                .into())
            }
        }
        self.problem.check()?;
        Ok(())
    }
}

/// The action set of a policy's controller: `spec`'s listed actions, or each variable's
/// grid as `policy` (the same spec, loaded) computes it.
pub fn action_set_of(spec: &PolicySpec, policy: &Policy<'_>) -> ActionSet {
    // Each variable's values as its controller computes them: the search's grid, or the
    // exhaustive scan's `per_dim` positions.
    let value = |a: &ActionSpace<'_>, k: u32| match &spec.controller {
        ControllerSpec::Exhaustive { per_dim } => a.value_of(k, u32::from(*per_dim) - 1),
        _ => a.grid_value(k),
    };
    let levels = |a: &ActionSpace<'_>| match &spec.controller {
        ControllerSpec::Exhaustive { per_dim } => u32::from(*per_dim).max(1),
        _ => a.levels(),
    };
    match &spec.controller {
        ControllerSpec::Discrete { actions } => ActionSet::Listed(
            actions
                .iter()
                .map(|a| a.iter().map(|&x| x as f64).collect())
                .collect(),
        ),
        _ => ActionSet::Grid {
            vars: policy
                .actions()
                .iter()
                .map(|a| (0..levels(a)).map(|k| f64::from(value(a, k))).collect())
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
    /// The listed parts ([`crate::deploy::PARTS`]) the blob fits at `deploy.period`.
    pub parts: Vec<String>,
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
        if self.parts.is_empty() {
            w.push(
                "the blob fits none of the listed parts (deploy::PARTS): \
                 set [deploy] max_blob_bytes and max_cycles to train one that does"
                    .into(),
            );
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

/// Learns a policy from `samples` as `cfg` says. The samples' shape must be the
/// problem's; nothing about a plant is assumed.
pub fn train(samples: &Samples, cfg: &TrainConfig, progress: &dyn Progress) -> Result<Trained> {
    samples.validate()?;
    let problem = &cfg.problem;
    if samples.state_dim != problem.states.len() || samples.action_dim != problem.actions.len() {
        return Err(TrainError::Samples(format!(
            "{} state and {} action variables, but problem {} has {} and {}",
            samples.state_dim,
            samples.action_dim,
            problem.name,
            problem.states.len(),
            problem.actions.len()
        )));
    }
    let mirrored;
    let samples = if cfg.mirror {
        mirrored = samples.with_mirror_images();
        &mirrored
    } else {
        samples
    };
    let t = cfg.template()?;
    let gamma = cfg.discount();
    let mut report = TrainReport {
        transitions: samples.rows.len(),
        ..TrainReport::default()
    };
    let policy = t.policy();
    let spaces: Vec<ActionSpace<'_>> = policy.actions().to_vec();
    let linear_data = || -> Result<dataset::LinearData> {
        Ok(match problem.controller {
            ControllerChoice::Bas | ControllerChoice::BasLevels => {
                dataset::bas(&expand(samples, &spaces, gamma), &t)
            }
            ControllerChoice::BasSeq => {
                dataset::bas(&expand_sequential(samples, &spaces, gamma), &t)
            }
            ControllerChoice::Discrete(_) | ControllerChoice::Axes => {
                dataset::discrete(samples, &t, gamma)?
            }
            ControllerChoice::Exhaustive(_) => dataset::exhaustive(samples, &t, gamma),
            ControllerChoice::Aam => dataset::aam(samples, &t, gamma),
        })
    };
    let with_weights = |weights: Vec<f32>| PolicySpec {
        weights,
        ..t.spec.clone()
    };
    let tree_params = || {
        problem.tree_params().ok_or_else(|| {
            TrainError::Setting(SettingError::new(
                "architecture.kind",
                "not trees",
                "trees for fqi-trees",
            ))
        })
    };
    let spec = match &problem.learner {
        Learner::Lspi(c) => {
            let data = linear_data()?;
            report.learning_samples = data.len();
            let (w, r) = lspi::lspi(&data, &t, c, progress)?;
            report.lspi = Some(r);
            with_weights(w)
        }
        Learner::Fqi(c) => {
            let data = linear_data()?;
            report.learning_samples = data.len();
            let (w, r) = fqi::fqi_least_squares(&data, &t, c, progress)?;
            report.fqi = Some(r);
            with_weights(w)
        }
        Learner::FqiTrees(c) if c.distill => {
            report.learning_samples = samples.rows.len();
            let params = tree_params()?;
            let (spec, r) = crate::distill::fqi_trees_distilled(
                samples,
                &t,
                c,
                &params,
                &problem.deploy,
                gamma,
                cfg.seed,
                progress,
            )?;
            report.fqi = Some(r);
            spec
        }
        Learner::FqiTrees(c) => {
            // Problem::check has refused trees for other controllers.
            let data = match problem.controller {
                ControllerChoice::Discrete(_) | ControllerChoice::Axes => {
                    TreeData::from_discrete(samples, &t, gamma)?
                }
                ControllerChoice::BasSeq => {
                    TreeData::from_binary(&expand_sequential(samples, &spaces, gamma), &t)
                }
                _ => TreeData::from_binary(&expand(samples, &spaces, gamma), &t),
            };
            report.learning_samples = data.block.len();
            let params = tree_params()?;
            let (spec, r) =
                fqi::fqi_trees(&data, &t, c, &params, &problem.deploy, cfg.seed, progress)?;
            report.fqi = Some(r);
            spec
        }
    };
    let blob = spec.to_blob()?;
    // Never written past the budget (fqi-trees grows within it; a linear policy's size
    // is its architecture's), nor slower than the part's decision allows.
    if let Some(budget) = problem.deploy.blob_budget() {
        if blob.len() > budget {
            return Err(TrainError::Budget {
                needed: blob.len(),
                budget,
                what: format!("the {} policy as trained", problem.learner.kind()),
            });
        }
    }
    let footprint = crate::deploy::Footprint::of(&Policy::new_checked(&blob)?, blob.len());
    report.parts = footprint
        .parts(problem.deploy.period())
        .iter()
        .map(|p| p.name.to_string())
        .collect();
    if let Some(budget) = problem.deploy.cycle_budget() {
        if u64::from(footprint.cycles) > budget {
            return Err(TrainError::Cycles {
                needed: footprint.cycles,
                budget,
                queries: footprint.queries,
            });
        }
    }
    Ok(Trained { spec, blob, report })
}

/// Collects `episodes` random episodes of `plant` (actions uniformly from the
/// controller's action set, seeded by `seed`) and trains on them. The plant must be the
/// problem's ([`Problem::check_plant`]).
pub fn train_random(
    plant: &dyn Plant,
    cfg: &TrainConfig,
    episodes: usize,
    seed: u64,
    progress: &dyn Progress,
) -> Result<Trained> {
    if episodes == 0 {
        return Err(SettingError::new("episodes", 0, "at least 1").into());
    }
    cfg.problem.check_plant(plant)?;
    cfg.check_mirror(plant)?;
    let set = cfg.action_set()?;
    let samples = crate::samples::collect(plant, episodes, &set, seed);
    train(&samples, cfg, progress)
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::samples::collect;
    use firmware_sim::plants::{build, Domain, PlantConfig};

    #[test]
    fn random_actions_are_the_controllers_own_grid_values_skew_included() {
        let toml = "name = \"skewed\"\ndiscount = 0.95\ncontroller = \"bas\"\n\
            [[states]]\nname = \"theta\"\nbounds = [-1.6, 1.6]\n\
            [[states]]\nname = \"omega\"\nbounds = [-6.0, 6.0]\n\
            [[actions]]\nname = \"F\"\nrange = [-50.0, 50.0]\nbits = 4\n\
            skew = { kind = \"power\", exponent = 2.0 }\n\
            [architecture]\nkind = \"polynomial\"\nterms = [[0, 0, 0], [1, 0, 1]]\n\
            [learner]\nkind = \"lspi\"\n";
        let cfg = TrainConfig::new(Problem::from_toml(toml, "skewed.toml").unwrap());
        let t = cfg.template().unwrap();
        let p = t.policy();
        let grid: Vec<f64> = (0..16)
            .map(|k| f64::from(p.actions()[0].grid_value(k)))
            .collect();
        // A power skew bunches the grid near the centre: not evenly spaced.
        assert!(grid[8] - grid[7] < 0.5 * (grid[15] - grid[14]));
        let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let samples = collect(plant.as_ref(), 5, &cfg.action_set().unwrap(), 1);
        assert!(samples.rows.len() > 10);
        for r in &samples.rows {
            assert!(
                grid.contains(&r.action[0]),
                "{} is off the grid",
                r.action[0]
            );
        }
    }
}
