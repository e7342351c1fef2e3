//! The closed loop: one runtime decision per control period against a plant.
//!
//! Each period the loop
//!
//! 1. converts the plant's `f64` state to the `f32` observation the firmware would read,
//!    adding seeded sensor noise if asked;
//! 2. asks the [`Decider`] for an action under the cycle budget (for a runtime
//!    [`Controller`] that is one [`Controller::decide`] call with a fresh [`SimCounter`], so
//!    the budget is in modelled Cortex-M4F cycles and the run is deterministic);
//! 3. saturates the action to the plant's range (the actuator's physical limits) and steps
//!    the plant, which adds its own actuator noise;
//! 4. accounts reward, discounted return, |action|, bits resolved and the action histogram.
//!
//! Randomness: episode `e` draws its start state and actuator noise from
//! `ChaCha8Rng::seed_from_u64(seed)` on stream `2e`, and its sensor noise from stream
//! `2e + 1`. Episodes are therefore independent and each is reproducible on its own, and
//! turning sensor noise on does not change the plant's noise sequence.
//!
//! The per-step loop allocates nothing (states, observations and actions live in fixed
//! arrays); only an opted-in trace grows a vector.

use std::io::Write;

use bas_runtime::{Controller, SimCounter, MAX_ACTION_VARS, UNLIMITED};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
#[cfg(feature = "serde")]
use serde::{ser::SerializeStruct, Serialize};

use crate::episode::{Episode, Start};
use crate::error::SimError;
use crate::plants::{saturate, Plant, Termination, MAX_PLANT_STATE};

/// Bins of the action histogram over each action variable's range.
pub const HISTOGRAM_BINS: usize = 50;

/// What a [`Decider`] decided for one control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeriodDecision {
    /// The requested action; only the first `plant.action_dim()` entries are used. The loop
    /// saturates it to the plant's range before applying it.
    pub action: [f32; MAX_ACTION_VARS],
    /// Resolution reached (bits per action variable, as the runtime reports it); 0 for a
    /// hand-written controller.
    pub bits: u8,
    /// Whether the budget cut the decision short.
    pub truncated: bool,
    /// Whether the runtime refused the decision and the safe action was applied instead.
    pub decide_error: bool,
}

impl PeriodDecision {
    /// A complete decision of `action` with no resolution information.
    pub fn new(action: &[f32]) -> Self {
        let mut a = [0f32; MAX_ACTION_VARS];
        for (dst, &src) in a.iter_mut().zip(action) {
            *dst = src;
        }
        PeriodDecision {
            action: a,
            bits: 0,
            truncated: false,
            decide_error: false,
        }
    }
}

/// Anything that turns an observation into an action once per period: a runtime
/// [`Controller`], or a hand-written law wrapped with [`hand_written`]. (The actuator is
/// the plant's physical device; the loop saturates to its limits.)
pub trait Decider {
    /// Name for reports: the runtime controller kind (`bas`, `aam`, ...) or a label.
    fn name(&self) -> &str;
    /// Forgets between-call state at the start of an episode.
    fn reset(&mut self);
    /// Decides the action for `state` within `budget` target cycles. (On a
    /// [`Controller`], `ctl.decide(..)` is the runtime's own method, which takes a cycle
    /// counter; this one is `Decider::decide(&mut ctl, ..)`.)
    fn decide(&mut self, state: &[f32], budget: u32) -> Result<PeriodDecision, SimError>;
    /// `(state_dim, action_dim)` the decider expects, if it knows; the loop checks them
    /// against the plant.
    fn dims(&self) -> Option<(usize, usize)> {
        None
    }
    /// Modelled target cycles of one complete decision, if the decider has a cost model.
    fn full_decision_cycles(&self) -> Option<u32> {
        None
    }
}

impl Decider for Controller<'_> {
    fn name(&self) -> &str {
        self.policy().controller().name()
    }

    fn reset(&mut self) {
        Controller::reset(self);
    }

    /// One `decide` with a fresh [`SimCounter`]. A refused decision (which the loop's own
    /// checks make unreachable short of a broken plant) actuates
    /// [`safe_action`](bas_runtime::Policy::safe_action) and is counted.
    #[inline]
    fn decide(&mut self, state: &[f32], budget: u32) -> Result<PeriodDecision, SimError> {
        Ok(
            match Controller::decide(self, state, budget, &mut SimCounter::new()) {
                Ok(d) => PeriodDecision {
                    bits: d.bits,
                    truncated: d.truncated,
                    ..PeriodDecision::new(&d.action)
                },
                Err(_) => PeriodDecision {
                    decide_error: true,
                    ..PeriodDecision::new(&self.policy().safe_action())
                },
            },
        )
    }

    fn dims(&self) -> Option<(usize, usize)> {
        Some((self.policy().state_dim(), self.policy().actions().len()))
    }

    fn full_decision_cycles(&self) -> Option<u32> {
        Some(crate::cycles::full_decision_cycles(self))
    }
}

/// A hand-written control law behind the [`Decider`] interface; see [`hand_written`].
#[derive(Clone, Debug)]
pub struct FnDecider<F> {
    name: String,
    law: F,
}

/// Wraps `law(observation, action_out)` as a [`Decider`] named `name`. The law writes
/// one value per action variable; it ignores the budget and reports 0 bits.
///
/// ```
/// use firmware_sim::closed_loop::{hand_written, run, LoopConfig};
/// use firmware_sim::plants::{build, Domain, PlantConfig};
///
/// let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
/// let mut pd = hand_written("pd", |s: &[f32], a: &mut [f32]| {
///     a[0] = (150.0 * s[0] + 30.0 * s[1]).clamp(-50.0, 50.0)
/// });
/// let cfg = LoopConfig { episodes: 2, steps: Some(300), ..LoopConfig::default() };
/// let report = run(plant.as_ref(), &mut pd, &cfg).unwrap();
/// assert_eq!(report.success_rate, 1.0);
/// ```
pub fn hand_written<F: FnMut(&[f32], &mut [f32])>(name: &str, law: F) -> FnDecider<F> {
    FnDecider {
        name: name.to_string(),
        law,
    }
}

impl<F: FnMut(&[f32], &mut [f32])> Decider for FnDecider<F> {
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {}

    #[inline]
    fn decide(&mut self, state: &[f32], _budget: u32) -> Result<PeriodDecision, SimError> {
        let mut decided = PeriodDecision::new(&[]);
        (self.law)(state, &mut decided.action);
        Ok(decided)
    }
}

/// Sensor noise added to each component of the `f32` observation (not to the plant state).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum SensorNoise {
    /// Exact observations.
    #[default]
    None,
    /// Gaussian with this standard deviation.
    Gaussian(f64),
    /// Uniform in `[-w, w]` with this half-width `w`.
    Uniform(f64),
}

impl SensorNoise {
    fn width(self) -> f64 {
        match self {
            SensorNoise::None => 0.0,
            SensorNoise::Gaussian(w) | SensorNoise::Uniform(w) => w,
        }
    }

    #[inline]
    fn sample(self, rng: &mut ChaCha8Rng) -> f64 {
        match self {
            SensorNoise::None => 0.0,
            SensorNoise::Uniform(w) if w > 0.0 => rng.random_range(-w..=w),
            // Box-Muller; `1 - u` lies in (0, 1], so the logarithm is finite.
            SensorNoise::Gaussian(s) if s > 0.0 => {
                let u1 = 1.0 - rng.random::<f64>();
                let u2: f64 = rng.random();
                s * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            }
            _ => 0.0,
        }
    }
}

/// How to run the loop.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopConfig {
    /// Number of episodes (at least 1).
    pub episodes: usize,
    /// Steps per episode; `None` means the plant's [`test_horizon`](Plant::test_horizon).
    pub steps: Option<usize>,
    /// Cycle budget per decision, in target cycles ([`UNLIMITED`] by default).
    pub budget_cycles: u32,
    /// Noise on the observation.
    pub sensor_noise: SensorNoise,
    /// Seed of every random stream of the run.
    pub seed: u64,
    /// Whether to keep every step in [`Report::trace`].
    pub record_trace: bool,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            episodes: 100,
            steps: None,
            budget_cycles: UNLIMITED,
            sensor_noise: SensorNoise::None,
            seed: 0,
            record_trace: false,
        }
    }
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize), serde(rename_all = "lowercase"))]
pub enum Ending {
    /// The goal was reached (goal tasks only).
    Goal,
    /// A constraint was violated.
    Failed,
    /// The horizon ran out.
    Horizon,
}

/// What one episode did.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize))]
pub struct EpisodeReport {
    /// Goal reached (goal tasks), or the whole horizon survived without failing.
    pub success: bool,
    /// How the episode ended.
    pub ending: Ending,
    /// Control periods simulated.
    pub steps: usize,
    /// Sum of rewards.
    pub total_return: f64,
    /// `sum_t gamma^t r_t` with the plant's discount.
    pub discounted_return: f64,
    /// Mean |applied action| per action variable.
    pub mean_abs_action: Vec<f64>,
    /// Mean bits resolved per decision.
    pub mean_bits: f64,
    /// Decisions the budget cut short.
    pub truncated_decisions: u64,
    /// Decisions the runtime refused (the safe action was applied).
    pub decide_errors: u64,
}

/// Histogram of one action variable's applied values.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize))]
pub struct Histogram {
    /// `bins + 1` edges from the range's low end to its high end; the last bin includes
    /// the high end.
    pub edges: Vec<f64>,
    /// Count per bin.
    pub counts: Vec<u64>,
}

impl Histogram {
    fn new(lo: f64, hi: f64, bins: usize) -> Self {
        Histogram {
            edges: (0..=bins)
                .map(|i| lo + (hi - lo) * i as f64 / bins as f64)
                .collect(),
            counts: vec![0; bins],
        }
    }

    #[inline]
    fn add(&mut self, x: f64) {
        let bins = self.counts.len();
        let (lo, hi) = (self.edges[0], self.edges[bins]);
        let k = (((x - lo) / (hi - lo)) * bins as f64) as usize; // saturating cast
        if let Some(c) = self.counts.get_mut(k.min(bins - 1)) {
            *c += 1;
        }
    }
}

/// One control period of a trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceRow {
    /// Episode index.
    pub episode: u32,
    /// Step within the episode, from 0.
    pub step: u32,
    state: [f64; MAX_PLANT_STATE],
    action: [f64; MAX_ACTION_VARS],
    state_dim: u8,
    action_dim: u8,
    /// Bits the decision resolved.
    pub bits: u8,
    /// Reward of the transition.
    pub reward: f64,
    /// Whether the episode ended with this transition.
    pub terminal: bool,
}

impl TraceRow {
    /// The true plant state the period started in.
    pub fn state(&self) -> &[f64] {
        &self.state[..self.state_dim as usize]
    }

    /// The applied (saturated) action.
    pub fn action(&self) -> &[f64] {
        &self.action[..self.action_dim as usize]
    }
}

#[cfg(feature = "serde")]
impl Serialize for TraceRow {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("TraceRow", 7)?;
        st.serialize_field("episode", &self.episode)?;
        st.serialize_field("step", &self.step)?;
        st.serialize_field("state", self.state())?;
        st.serialize_field("action", self.action())?;
        st.serialize_field("bits", &self.bits)?;
        st.serialize_field("reward", &self.reward)?;
        st.serialize_field("terminal", &self.terminal)?;
        st.end()
    }
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize))]
pub struct Report {
    /// Plant name.
    pub domain: String,
    /// Decider name.
    pub controller: String,
    /// State variables.
    pub state_dim: usize,
    /// Action variables.
    pub action_dim: usize,
    /// Steps per episode the run allowed.
    pub horizon: usize,
    /// The run's seed.
    pub seed: u64,
    /// The budget per decision, `None` when unlimited.
    pub budget_cycles: Option<u32>,
    /// Modelled cycles of one complete decision, when the decider has a cost model.
    pub full_decision_cycles: Option<u32>,
    /// Per-episode results.
    pub episodes: Vec<EpisodeReport>,
    /// Fraction of successful episodes.
    pub success_rate: f64,
    /// Mean episode length.
    pub mean_steps: f64,
    /// Mean total return.
    pub mean_return: f64,
    /// Mean discounted return.
    pub mean_discounted_return: f64,
    /// Mean |applied action| per variable over all steps of all episodes.
    pub mean_abs_action: Vec<f64>,
    /// Mean bits resolved over all decisions.
    pub mean_bits_resolved: f64,
    /// Total decisions.
    pub decisions: u64,
    /// Decisions the budget cut short.
    pub truncated_decisions: u64,
    /// Decisions the runtime refused.
    pub decide_errors: u64,
    /// Applied-action histogram per variable ([`HISTOGRAM_BINS`] bins over its range).
    pub histogram: Vec<Histogram>,
    /// Every step, when [`LoopConfig::record_trace`] was set.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub trace: Option<Vec<TraceRow>>,
}

impl Report {
    /// Writes the trace (if recorded) as CSV: `episode,step,s0..,a0..,bits,reward,terminal`,
    /// numbers in shortest round-trip form, `terminal` as 0 or 1.
    pub fn write_trace_csv<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        let mut header = String::from("episode,step");
        for i in 0..self.state_dim {
            header.push_str(&format!(",s{i}"));
        }
        for j in 0..self.action_dim {
            header.push_str(&format!(",a{j}"));
        }
        writeln!(w, "{header},bits,reward,terminal")?;
        for r in self.trace.iter().flatten() {
            write!(w, "{},{}", r.episode, r.step)?;
            for v in r.state() {
                write!(w, ",{v}")?;
            }
            for v in r.action() {
                write!(w, ",{v}")?;
            }
            writeln!(w, ",{},{},{}", r.bits, r.reward, u8::from(r.terminal))?;
        }
        w.flush()
    }
}

/// Runs `cfg.episodes` test episodes of `decider` against `plant`.
///
/// Errors: zero episodes or steps, invalid sensor noise, a decider whose dimensions do
/// not match the plant's, or a decider that fails.
pub fn run(
    plant: &dyn Plant,
    decider: &mut dyn Decider,
    cfg: &LoopConfig,
) -> Result<Report, SimError> {
    if cfg.episodes == 0 {
        return Err(SimError::ZeroEpisodes);
    }
    let horizon = cfg.steps.unwrap_or_else(|| plant.test_horizon());
    if horizon == 0 {
        return Err(SimError::ZeroSteps);
    }
    let noise = cfg.sensor_noise;
    if !(noise.width().is_finite() && noise.width() >= 0.0) {
        return Err(SimError::InvalidSensorNoise(noise.width()));
    }
    let sd = plant.state_dim();
    let ad = plant.action_dim();
    if let Some((s, a)) = decider.dims() {
        if (s, a) != (sd, ad) {
            return Err(SimError::Shape {
                plant: plant.name(),
                plant_state: sd,
                plant_actions: ad,
                policy_state: s,
                policy_actions: a,
            });
        }
    }
    let ranges: Vec<(f64, f64)> = (0..ad).map(|j| plant.action_range(j)).collect();
    let mut histogram: Vec<Histogram> = ranges
        .iter()
        .map(|&(lo, hi)| Histogram::new(lo, hi, HISTOGRAM_BINS))
        .collect();
    let gamma = plant.discount();
    let mut trace = cfg.record_trace.then(Vec::new);
    let mut episodes = Vec::with_capacity(cfg.episodes);
    let mut abs_total = [0f64; MAX_ACTION_VARS];
    let mut bits_total = 0u64;
    let mut decisions = 0u64;

    let mut obs = [0f32; MAX_PLANT_STATE];
    let mut action = [0f64; MAX_ACTION_VARS];
    for e in 0..cfg.episodes {
        let mut episode = Episode::new(plant, Start::Test, cfg.seed, e as u64);
        decider.reset();
        let mut abs = [0f64; MAX_ACTION_VARS];
        let (mut bits, mut truncated, mut errors) = (0u64, 0u64, 0u64);
        let (mut total, mut discounted, mut discount) = (0f64, 0f64, 1f64);
        let mut ending = Ending::Horizon;
        let mut steps = 0;
        while steps < horizon {
            let mut state = [0f64; MAX_PLANT_STATE];
            state[..sd].copy_from_slice(episode.state());
            for (o, &s) in obs.iter_mut().zip(&state[..sd]) {
                *o = (s + noise.sample(&mut episode.streams.sensor)) as f32;
            }
            let decided = decider.decide(&obs[..sd], cfg.budget_cycles)?;
            for j in 0..ad {
                let (lo, hi) = ranges[j];
                action[j] = saturate(f64::from(decided.action[j]), lo, hi);
                abs[j] += action[j].abs();
                histogram[j].add(action[j]);
            }
            bits += u64::from(decided.bits);
            truncated += u64::from(decided.truncated);
            errors += u64::from(decided.decide_error);
            let out = episode.step(&action[..ad]);
            total += out.reward;
            discounted += discount * out.reward;
            discount *= gamma;
            if let Some(t) = trace.as_mut() {
                t.push(TraceRow {
                    episode: e as u32,
                    step: steps as u32,
                    state,
                    action,
                    state_dim: sd as u8,
                    action_dim: ad as u8,
                    bits: decided.bits,
                    reward: out.reward,
                    terminal: out.termination.is_terminal(),
                });
            }
            steps += 1;
            match out.termination {
                Termination::Running => {}
                Termination::Failed => {
                    ending = Ending::Failed;
                    break;
                }
                Termination::Goal => {
                    ending = Ending::Goal;
                    break;
                }
            }
        }
        let success = if plant.goal_task() {
            ending == Ending::Goal
        } else {
            ending == Ending::Horizon
        };
        for j in 0..ad {
            abs_total[j] += abs[j];
        }
        bits_total += bits;
        decisions += steps as u64;
        episodes.push(EpisodeReport {
            success,
            ending,
            steps,
            total_return: total,
            discounted_return: discounted,
            mean_abs_action: abs[..ad].iter().map(|a| a / steps as f64).collect(),
            mean_bits: bits as f64 / steps as f64,
            truncated_decisions: truncated,
            decide_errors: errors,
        });
    }
    let n = episodes.len() as f64;
    let mean = |f: &dyn Fn(&EpisodeReport) -> f64| episodes.iter().map(f).sum::<f64>() / n;
    Ok(Report {
        domain: plant.name().to_string(),
        controller: decider.name().to_string(),
        state_dim: sd,
        action_dim: ad,
        horizon,
        seed: cfg.seed,
        budget_cycles: (cfg.budget_cycles != UNLIMITED).then_some(cfg.budget_cycles),
        full_decision_cycles: decider.full_decision_cycles(),
        success_rate: mean(&|e| f64::from(u8::from(e.success))),
        mean_steps: mean(&|e| e.steps as f64),
        mean_return: mean(&|e| e.total_return),
        mean_discounted_return: mean(&|e| e.discounted_return),
        mean_abs_action: abs_total[..ad]
            .iter()
            .map(|a| a / decisions as f64)
            .collect(),
        mean_bits_resolved: bits_total as f64 / decisions as f64,
        decisions,
        truncated_decisions: episodes.iter().map(|e| e.truncated_decisions).sum(),
        decide_errors: episodes.iter().map(|e| e.decide_errors).sum(),
        histogram,
        trace,
        episodes,
    })
}

/// The README's examples, compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

#[cfg(test)]
mod test {
    use super::*;
    use crate::episode::Streams;
    use crate::plants::{build, Domain, PlantConfig};

    #[test]
    fn histogram_bins_cover_the_range_inclusively() {
        let mut h = Histogram::new(-50.0, 50.0, 50);
        for x in [-50.0, -49.0, 0.0, 49.99, 50.0] {
            h.add(x);
        }
        assert_eq!(h.edges.len(), 51);
        assert_eq!((h.edges[0], h.edges[25], h.edges[50]), (-50.0, 0.0, 50.0));
        assert_eq!(h.counts[0], 2);
        assert_eq!(h.counts[25], 1);
        assert_eq!(h.counts[49], 2);
    }

    #[test]
    fn gaussian_sensor_noise_has_its_moments() {
        let mut rng = Streams::new(1, 0).sensor;
        let n = 20_000;
        let xs: Vec<f64> = (0..n)
            .map(|_| SensorNoise::Gaussian(0.5).sample(&mut rng))
            .collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n as f64;
        assert!(m.abs() < 0.02, "{m}");
        assert!((v.sqrt() - 0.5).abs() < 0.02, "{v}");
        let mut rng = Streams::new(1, 0).sensor;
        assert!((0..1000).all(|_| SensorNoise::Uniform(0.1).sample(&mut rng).abs() <= 0.1));
    }

    #[test]
    fn config_errors() {
        let plant = build(Domain::DoubleIntegrator, &PlantConfig::default()).unwrap();
        let mut zero = hand_written("zero", |_: &[f32], a: &mut [f32]| a[0] = 0.0);
        let mut bad = |cfg: LoopConfig| run(plant.as_ref(), &mut zero, &cfg).unwrap_err();
        assert!(matches!(
            bad(LoopConfig {
                episodes: 0,
                ..LoopConfig::default()
            }),
            SimError::ZeroEpisodes
        ));
        assert!(matches!(
            bad(LoopConfig {
                steps: Some(0),
                ..LoopConfig::default()
            }),
            SimError::ZeroSteps
        ));
        assert!(matches!(
            bad(LoopConfig {
                sensor_noise: SensorNoise::Gaussian(-1.0),
                ..LoopConfig::default()
            }),
            SimError::InvalidSensorNoise(_)
        ));
    }

    #[test]
    fn sensor_noise_does_not_change_the_plant_stream() {
        // The start state comes from the plant stream: identical with and without noise.
        let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let mut zero = hand_written("zero", |_: &[f32], a: &mut [f32]| a[0] = 0.0);
        let cfg = LoopConfig {
            episodes: 3,
            steps: Some(5),
            record_trace: true,
            ..LoopConfig::default()
        };
        let a = run(plant.as_ref(), &mut zero, &cfg).unwrap();
        let noisy = LoopConfig {
            sensor_noise: SensorNoise::Gaussian(0.1),
            ..cfg
        };
        let b = run(plant.as_ref(), &mut zero, &noisy).unwrap();
        // With a zero controller the observation does not matter: same trajectory.
        assert_eq!(a.trace, b.trace);
    }
}
