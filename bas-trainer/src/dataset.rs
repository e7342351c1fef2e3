//! Learning data: binary or environment samples turned into the runtime's features.
//!
//! A [`Template`] is a preset policy with zero weights, encoded and loaded by the
//! runtime: every input normalisation and every feature value below comes from the
//! runtime's code, in `f32`, exactly as the deployed policy will compute it.

use bas_runtime::search::SequentialSearch;
use bas_runtime::trainer_support::le::F32s;
use bas_runtime::{
    BasisSpec, ControllerKind, ControllerSpec, Policy, PolicySpec, Search, TreeNodeSpec, MAX_INPUTS,
};

use crate::error::{Result, TrainError};
use crate::expand::BinarySample;
use crate::samples::Samples;

/// A preset policy with placeholder weights, kept encoded so the runtime can read it.
#[derive(Clone, Debug)]
pub struct Template {
    /// The policy description (weights are placeholders).
    pub spec: PolicySpec,
    blob: Vec<u8>,
}

impl Template {
    /// Encodes `spec` with zero weights (a linear basis) or one zero leaf per block (a
    /// tree ensemble), so that the runtime accepts it.
    pub fn new(mut spec: PolicySpec) -> Result<Self> {
        let blocks = spec.controller.blocks(&spec.actions);
        match &mut spec.basis {
            BasisSpec::Trees {
                trees_per_block,
                roots,
                nodes,
                ..
            } => {
                *trees_per_block = 1;
                *roots = (0..blocks as u32).collect();
                *nodes = vec![
                    TreeNodeSpec {
                        feature: None,
                        value: 0.0,
                        right: 0,
                    };
                    blocks
                ];
                spec.weights.clear();
            }
            _ => {
                let blob = PolicySpec {
                    weights: vec![],
                    ..spec.clone()
                };
                // The feature count comes from the runtime, not from a second formula.
                let features = features_of(&blob);
                spec.weights = vec![0.0; features * blocks];
            }
        }
        let blob = spec.to_blob()?;
        Ok(Template { spec, blob })
    }

    /// The runtime's view of the template.
    pub fn policy(&self) -> Policy<'_> {
        // The blob was validated when the template was made.
        Policy::new_checked(&self.blob).unwrap_or_else(|e| unreachable!("template blob: {e}"))
    }

    /// The template with `weights`, encoded.
    pub fn blob_with(&self, weights: &[f32]) -> Result<Vec<u8>> {
        let spec = PolicySpec {
            weights: weights.to_vec(),
            ..self.spec.clone()
        };
        if weights.iter().any(|w| !w.is_finite()) {
            return Err(TrainError::Learning("non-finite weights".into()));
        }
        Ok(spec.to_blob()?)
    }
}

/// Number of features of a linear basis spec, as the runtime counts them.
fn features_of(spec: &PolicySpec) -> usize {
    match &spec.basis {
        BasisSpec::Rbf {
            constant, levels, ..
        } => usize::from(*constant) + levels.iter().map(Vec::len).product::<usize>(),
        BasisSpec::Poly { terms, .. } => terms.len(),
        BasisSpec::Trees { .. } | BasisSpec::CompactTrees { .. } => 0,
    }
}

/// Normalised basis input for raw `state` and `point`, through the runtime.
#[inline]
pub fn input(policy: &Policy<'_>, state: &[f32], point: &[f32]) -> [f32; MAX_INPUTS] {
    let mut z = [0f32; MAX_INPUTS];
    let sd = state.len().min(MAX_INPUTS);
    policy.normalise(state, &mut z[..sd]);
    policy.normalise_from(sd, point, &mut z[sd..]);
    z
}

/// Appends the features of `z` to `out`, through the runtime.
#[inline]
pub fn push_features(policy: &Policy<'_>, z: &[f32], out: &mut Vec<f32>) {
    policy
        .basis()
        .for_each_feature(z, policy.kernel(), |phi| out.push(phi));
}

/// How the next decision is found when the policy changes.
#[derive(Clone, Debug)]
pub enum Next {
    /// The next point's features are fixed; the next block is the greedy one among the
    /// allowed blocks (`allowed` is a bit mask per sample).
    Cached {
        /// `n x features` next features.
        phi: Vec<f32>,
        /// Allowed blocks at each next point.
        allowed: Vec<u64>,
    },
    /// Exhaustive controllers: the next action is found by the runtime's full scan over
    /// the candidates at each next state (`n x state_dim`).
    Scan {
        /// The next states.
        states: Vec<f32>,
    },
}

/// Samples for a linear architecture with one weight block per decision choice.
#[derive(Clone, Debug)]
pub struct LinearData {
    /// Features per block.
    pub features: usize,
    /// Number of blocks.
    pub blocks: usize,
    /// `n x features` features of each sample's input.
    pub phi: Vec<f32>,
    /// The block (decision) each sample took.
    pub block: Vec<u16>,
    /// Rewards.
    pub reward: Vec<f64>,
    /// Per-sample discounts (0 where terminal).
    pub discount: Vec<f64>,
    /// The next decision.
    pub next: Next,
}

impl LinearData {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.block.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.block.is_empty()
    }

    /// Features of sample `i`.
    #[inline]
    pub fn phi(&self, i: usize) -> &[f32] {
        &self.phi[i * self.features..(i + 1) * self.features]
    }
}

/// Bit mask of the blocks allowed at search step `step`: the joint choices of BAS, or
/// the current variable's two blocks of sequential BAS.
pub fn allowed_mask(policy: &Policy<'_>, step: u8) -> u64 {
    if let ControllerKind::BasSequential = policy.controller() {
        let mut s = SequentialSearch::new(policy.actions());
        for _ in 0..step {
            s.apply(false);
        }
        return s.allowed_mask();
    }
    let mut s = Search::new(policy.actions());
    for _ in 0..step {
        s.apply(0);
    }
    // BAS with blocks per level: the step's own group of `2^n` blocks.
    match policy.controller() {
        ControllerKind::BasLevels => {
            s.allowed_mask() << (usize::from(step) << policy.actions().len())
        }
        _ => s.allowed_mask(),
    }
}

/// The block binary sample `b` teaches: its choice, within its level's group for BAS
/// with blocks per level.
pub fn block_of(policy: &Policy<'_>, b: &BinarySample) -> u16 {
    match policy.controller() {
        ControllerKind::BasLevels => {
            ((usize::from(b.step) << policy.actions().len()) + b.choice) as u16
        }
        _ => b.choice as u16,
    }
}

/// Allowed-block masks of every search step, indexed by step (the last entry is the
/// step after the final decision, never used as a next step but harmless).
fn masks_by_step(policy: &Policy<'_>) -> Vec<u64> {
    let steps = match policy.controller() {
        ControllerKind::BasSequential => SequentialSearch::new(policy.actions()).steps(),
        _ => u16::from(Search::new(policy.actions()).steps()),
    };
    (0..=steps.min(u16::from(u8::MAX)) as u8)
        .map(|s| allowed_mask(policy, s))
        .collect()
}

/// The allowed mask at each binary sample's next point.
pub fn next_masks(policy: &Policy<'_>, binary: &[BinarySample]) -> Vec<u64> {
    let masks = masks_by_step(policy);
    binary
        .iter()
        .map(|b| masks.get(b.next_step as usize).copied().unwrap_or(0))
        .collect()
}

/// BAS (joint or sequential): the expanded binary samples.
pub fn bas(binary: &[BinarySample], t: &Template) -> LinearData {
    let p = t.policy();
    let nf = p.basis().features();
    // Features are independent per sample: compute fixed chunks in parallel and join
    // them in order, so the result does not depend on the thread count.
    use rayon::prelude::*;
    let parts: Vec<(Vec<f32>, Vec<f32>)> = binary
        .par_chunks(CHUNK)
        .map(|chunk| {
            let (mut phi, mut next) = (
                Vec::with_capacity(chunk.len() * nf),
                Vec::with_capacity(chunk.len() * nf),
            );
            for b in chunk {
                push_features(&p, &input(&p, &b.state, &b.point), &mut phi);
                push_features(&p, &input(&p, &b.next_state, &b.next_point), &mut next);
            }
            (phi, next)
        })
        .collect();
    let mut phi = Vec::with_capacity(binary.len() * nf);
    let mut next = Vec::with_capacity(binary.len() * nf);
    for (a, b) in parts {
        phi.extend(a);
        next.extend(b);
    }
    LinearData {
        features: nf,
        blocks: p.blocks(),
        phi,
        block: binary.iter().map(|b| block_of(&p, b)).collect(),
        reward: binary.iter().map(|b| b.reward).collect(),
        discount: binary.iter().map(|b| b.discount).collect(),
        next: Next::Cached {
            phi: next,
            allowed: next_masks(&p, binary),
        },
    }
}

fn as_f32(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Index of the listed action nearest to `a`.
pub fn nearest_listed(list: &[Vec<f32>], a: &[f64]) -> usize {
    let d = |row: &Vec<f32>| -> f64 {
        row.iter()
            .zip(a)
            .map(|(&x, &y)| (x as f64 - y).powi(2))
            .sum()
    };
    (0..list.len())
        .min_by(|&i, &j| d(&list[i]).total_cmp(&d(&list[j])))
        .unwrap_or(0)
}

/// Discrete controllers: one sample per transition, block = the nearest listed action.
pub fn discrete(samples: &Samples, t: &Template, gamma: f64) -> Result<LinearData> {
    let ControllerSpec::Discrete { actions } = &t.spec.controller else {
        return Err(TrainError::Config("not a discrete controller".into()));
    };
    let p = t.policy();
    let nf = p.basis().features();
    let (mut phi, mut next) = (Vec::new(), Vec::new());
    for r in &samples.rows {
        push_features(&p, &input(&p, &as_f32(&r.state), &[]), &mut phi);
        push_features(&p, &input(&p, &as_f32(&r.next), &[]), &mut next);
    }
    let all = (1u64 << p.blocks()) - 1;
    Ok(LinearData {
        features: nf,
        blocks: p.blocks(),
        phi,
        block: samples
            .rows
            .iter()
            .map(|r| nearest_listed(actions, &r.action) as u16)
            .collect(),
        reward: samples.rewards(),
        discount: samples.discounts(gamma),
        next: Next::Cached {
            phi: next,
            allowed: vec![all; samples.rows.len()],
        },
    })
}

/// The combined state-action approximator: one block, next action by a full scan.
pub fn exhaustive(samples: &Samples, t: &Template, gamma: f64) -> LinearData {
    let p = t.policy();
    let nf = p.basis().features();
    let mut phi = Vec::new();
    let mut states = Vec::new();
    for r in &samples.rows {
        push_features(
            &p,
            &input(&p, &as_f32(&r.state), &as_f32(&r.action)),
            &mut phi,
        );
        states.extend(r.next.iter().map(|&x| x as f32));
    }
    LinearData {
        features: nf,
        blocks: 1,
        phi,
        block: vec![0; samples.rows.len()],
        reward: samples.rewards(),
        discount: samples.discounts(gamma),
        next: Next::Scan { states },
    }
}

/// AAM's learning scheme (Pazis & Lagoudakis 2009) from random episodes: the augmented
/// state is `(s_t, a_{t-1})` (the centre before an episode's first step), the decision
/// is whether `a_t` lies above `a_{t-1}` (per variable), and the next augmented state is
/// `(s_{t+1}, a_t)`.
pub fn aam(samples: &Samples, t: &Template, gamma: f64) -> LinearData {
    let p = t.policy();
    let nf = p.basis().features();
    let centre: Vec<f32> = p.safe_action().to_vec();
    let (mut phi, mut next, mut block) = (Vec::new(), Vec::new(), Vec::new());
    let mut prev = centre.clone();
    let mut last_episode = None;
    for r in &samples.rows {
        if last_episode != Some(r.episode) || r.step == 0 {
            prev = centre.clone();
        }
        last_episode = Some(r.episode);
        let a = as_f32(&r.action);
        push_features(&p, &input(&p, &as_f32(&r.state), &prev), &mut phi);
        push_features(&p, &input(&p, &as_f32(&r.next), &a), &mut next);
        let c = a
            .iter()
            .zip(&prev)
            .enumerate()
            .fold(0u16, |c, (j, (x, y))| if x > y { c | (1 << j) } else { c });
        block.push(c);
        prev = a;
    }
    let all = (1u64 << p.blocks()) - 1;
    LinearData {
        features: nf,
        blocks: p.blocks(),
        phi,
        block,
        reward: samples.rewards(),
        discount: samples.discounts(gamma),
        next: Next::Cached {
            phi: next,
            allowed: vec![all; samples.rows.len()],
        },
    }
}

/// Weights as the runtime reads them (little-endian bytes).
pub fn weight_bytes(w: &[f32]) -> Vec<u8> {
    w.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Block values of cached features `phi` under `weights`, by the runtime's own dot
/// product, so the greedy choice here is the deployed policy's.
#[inline]
pub fn block_values(phi: &[f32], weights: F32s<'_>, features: usize, out: &mut [f32]) {
    let mut acc = bas_runtime::trainer_support::LinearValues::new(out, weights, features);
    for &f in phi {
        acc.push(f);
    }
}

/// The greedy next decision of every sample under some weights.
#[derive(Clone, Debug)]
pub struct NextEval {
    /// Greedy block at each next point (0 where the sample is terminal).
    pub block: Vec<u16>,
    /// Its value, `max Q(x', .)` (0 where terminal).
    pub value: Vec<f32>,
    /// Next features, when the next action had to be searched (exhaustive).
    pub phi: Option<Vec<f32>>,
    /// The greedy decision itself, for counting how many change between policies: the
    /// block, or the searched action's bits.
    pub decision: Vec<u64>,
}

/// Samples per parallel work item: fixed, so results do not depend on the thread count.
pub const CHUNK: usize = 4096;

impl LinearData {
    /// The greedy next decisions under `weights` (`blocks x features`, f32 as deployed).
    pub fn greedy_next(&self, t: &Template, weights: &[f32]) -> Result<NextEval> {
        use rayon::prelude::*;
        let bytes = weight_bytes(weights);
        let w = F32s::new_checked(&bytes)
            .map_err(|_| TrainError::Learning("non-finite weights".into()))?;
        let n = self.len();
        let nf = self.features;
        match &self.next {
            Next::Cached { phi, allowed } => {
                let parts: Vec<(Vec<u16>, Vec<f32>)> = (0..n.div_ceil(CHUNK))
                    .into_par_iter()
                    .map(|c| {
                        let range = c * CHUNK..((c + 1) * CHUNK).min(n);
                        let mut blocks = Vec::with_capacity(range.len());
                        let mut values = Vec::with_capacity(range.len());
                        let mut out = vec![0f32; self.blocks];
                        for i in range {
                            if self.discount[i] == 0.0 {
                                blocks.push(0);
                                values.push(0.0);
                                continue;
                            }
                            block_values(&phi[i * nf..(i + 1) * nf], w, nf, &mut out);
                            let mask = allowed[i];
                            let (b, v) = bas_runtime::trainer_support::argmax(&out, mask);
                            blocks.push(b as u16);
                            values.push(v);
                        }
                        (blocks, values)
                    })
                    .collect();
                let (mut block, mut value) = (Vec::with_capacity(n), Vec::with_capacity(n));
                for (b, v) in parts {
                    block.extend(b);
                    value.extend(v);
                }
                Ok(NextEval {
                    decision: block.iter().map(|&b| b as u64).collect(),
                    block,
                    value,
                    phi: None,
                })
            }
            Next::Scan { states } => {
                let blob = t.blob_with(weights)?;
                let policy = Policy::new_checked(&blob)?;
                let sd = policy.state_dim();
                type Part = (Vec<f32>, Vec<f32>, Vec<u64>);
                let parts: Vec<Part> = (0..n.div_ceil(CHUNK))
                    .into_par_iter()
                    .map(|c| {
                        let mut ctl = bas_runtime::Controller::new(policy.clone());
                        let range = c * CHUNK..((c + 1) * CHUNK).min(n);
                        let mut phi = Vec::with_capacity(range.len() * nf);
                        let mut values = Vec::with_capacity(range.len());
                        let mut decisions = Vec::with_capacity(range.len());
                        let mut out = [0f32; 1];
                        for i in range {
                            let s = &states[i * sd..(i + 1) * sd];
                            let a = ctl
                                .decide(
                                    s,
                                    bas_runtime::UNLIMITED,
                                    &mut bas_runtime::SimCounter::new(),
                                )
                                .map(|d| d.action)
                                .unwrap_or_else(|_| policy.safe_action());
                            decisions.push(
                                a.iter()
                                    .fold(0u64, |h, v| h.rotate_left(32) ^ v.to_bits() as u64),
                            );
                            let start = phi.len();
                            push_features(&policy, &input(&policy, s, &a), &mut phi);
                            block_values(&phi[start..], w, nf, &mut out);
                            values.push(if self.discount[i] == 0.0 { 0.0 } else { out[0] });
                        }
                        (phi, values, decisions)
                    })
                    .collect();
                let (mut phi, mut value) = (Vec::with_capacity(n * nf), Vec::with_capacity(n));
                let mut decision = Vec::with_capacity(n);
                for (p, v, d) in parts {
                    phi.extend(p);
                    value.extend(v);
                    decision.extend(d);
                }
                Ok(NextEval {
                    block: vec![0; n],
                    value,
                    phi: Some(phi),
                    decision,
                })
            }
        }
    }

    /// The next features of sample `i` under `eval`.
    #[inline]
    pub fn next_phi<'e>(&'e self, eval: &'e NextEval, i: usize) -> &'e [f32] {
        let nf = self.features;
        match (&eval.phi, &self.next) {
            (Some(p), _) => &p[i * nf..(i + 1) * nf],
            (None, Next::Cached { phi, .. }) => &phi[i * nf..(i + 1) * nf],
            (None, Next::Scan { .. }) => &[],
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::chain::{self, GAMMA};

    #[test]
    fn discrete_data_of_the_chain_by_hand() {
        let (_, d) = chain::linear_data("kind = \"lspi\"", true);
        // s in [0, 1] is normalised to [-1, 1]; the features are (1, z).
        let phi = |s: f32| vec![1.0, 2.0 * s - 1.0];
        assert_eq!((d.features, d.blocks, d.len()), (2, 2, 4));
        assert_eq!(d.phi, [phi(0.), phi(0.), phi(1.), phi(1.)].concat());
        // Left is block 0, right block 1 (the controller's actions, nearest).
        assert_eq!(d.block, [0, 1, 0, 1]);
        assert_eq!(d.reward, [0.0, 0.0, 0.0, 1.0]);
        // A terminal next state is not bootstrapped from.
        assert_eq!(d.discount, [GAMMA, GAMMA, GAMMA, 0.0]);
        let Next::Cached { phi: next, allowed } = &d.next else {
            panic!("a discrete controller caches its next features");
        };
        assert_eq!(next, &[phi(0.), phi(1.), phi(0.), phi(1.)].concat());
        assert_eq!(allowed, &[0b11; 4]);
    }

    #[test]
    fn greedy_next_takes_the_larger_allowed_block_and_zero_at_the_end() {
        let (t, d) = chain::linear_data("kind = \"lspi\"", true);
        // Left: 1 everywhere; right: 3 z, so -3 at state 0 and 3 at state 1.
        let next = d.greedy_next(&t, &[1.0, 0.0, 0.0, 3.0]).unwrap();
        assert_eq!(next.block, [0, 1, 0, 0]);
        assert_eq!(next.value, [1.0, 3.0, 1.0, 0.0]);
    }
}
