//! Building blobs (host side), with the `alloc` feature: the owned [`PolicySpec`] and its
//! encoder. Kept in the runtime crate so that the trainer and the
//! runtime cannot disagree on the format.

use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use super::{crc32, required_version, Body, Policy, MAGIC};
use crate::action::ActionSpace;
use crate::action::Skew;
use crate::basis::Basis;
use crate::basis::{
    CompactTrees, LeafCode, Poly, Rbf, RbfKernel, TreeNode, Trees, COMPACT_FEATURE,
    COMPACT_LEFT_LEAF, COMPACT_RIGHT_LEAF, LEAF, TREE_NODE_BYTES,
};
use crate::controller::ControllerKind;
use crate::le::F32s;
use crate::le::{f32_bytes, u32_bytes, U32s};
use crate::math::MathKernel;
use crate::{LoadError, MAX_ACTION_VARS};

/// How an action variable's grid is skewed (owned form of [`Skew`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum SkewSpec {
    /// Evenly spaced.
    Linear,
    /// Symmetric power law with this exponent.
    Power {
        /// The exponent `p`.
        exponent: f32,
    },
    /// Piecewise-linear table of action values from `lo` to `hi`.
    Table {
        /// The knots.
        knots: Vec<f32>,
    },
}

/// One action variable (owned form of [`ActionSpace`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionSpec {
    /// Lower end.
    pub lo: f32,
    /// Upper end.
    pub hi: f32,
    /// Resolution in bits.
    pub bits: u8,
    /// The skew.
    pub skew: SkewSpec,
}

/// The basis (owned form of [`Basis`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum BasisSpec {
    /// RBF grid: per-input level lists, last input fastest.
    Rbf {
        /// Whether a constant feature leads.
        constant: bool,
        /// The radial function.
        kernel: RbfKernel,
        /// The width.
        sigma: f32,
        /// Grid levels of each input.
        levels: Vec<Vec<f32>>,
    },
    /// Polynomial: one exponent row per term.
    Poly {
        /// Number of inputs.
        inputs: u8,
        /// Exponents, one row of `inputs` per term.
        terms: Vec<Vec<u8>>,
    },
    /// Tree ensemble.
    Trees {
        /// Number of inputs.
        inputs: u8,
        /// Trees averaged per block.
        trees_per_block: u16,
        /// First node of each tree, block after block.
        roots: Vec<u32>,
        /// All nodes in pre-order.
        nodes: Vec<TreeNodeSpec>,
    },
    /// Tree ensemble in the compact encoding (see
    /// [`CompactTrees`](crate::basis::CompactTrees)).
    CompactTrees {
        /// Number of inputs.
        inputs: u8,
        /// Trees averaged per block.
        trees_per_block: u16,
        /// Bytes of a right-child index: 2 or 4.
        index_bytes: u8,
        /// `(lo, step)` of each input's threshold grid.
        grid: Vec<(f32, f32)>,
        /// First split of each tree, block after block; tree `t`'s leaves start at
        /// `roots[t] + t`.
        roots: Vec<u32>,
        /// All splits, each tree's in pre-order.
        splits: Vec<CompactSplitSpec>,
        /// All leaves, each tree's in pre-order.
        leaves: CompactLeavesSpec,
    },
}

/// One compact split (owned form of a [`CompactSplit`](crate::basis::CompactSplit)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompactSplitSpec {
    /// Split input (0 to 15).
    pub feature: u8,
    /// Threshold code on the input's grid (go left when `x < lo + code * step`).
    pub threshold: u16,
    /// Whether the left child is a leaf (else it is the next split).
    pub left_leaf: bool,
    /// Whether the right child is a leaf.
    pub right_leaf: bool,
    /// The right child's index inside its tree: among the leaves if `right_leaf`,
    /// else among the splits.
    pub right: u32,
}

/// The leaves of a compact ensemble (owned form of the leaf array and [`LeafCode`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum CompactLeavesSpec {
    /// Raw `f32` values.
    F32 {
        /// The values.
        values: Vec<f32>,
    },
    /// `u16` codes of `offset + code * scale`.
    U16 {
        /// The value of code 0.
        offset: f32,
        /// The step between codes.
        scale: f32,
        /// The codes.
        codes: Vec<u16>,
    },
}

/// One tree node (owned form of [`TreeNode`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TreeNodeSpec {
    /// Split input, or `None` for a leaf.
    pub feature: Option<u16>,
    /// Threshold of a split (go left when `x < value`), value of a leaf.
    pub value: f32,
    /// Absolute index of a split's right child.
    pub right: u32,
}

/// The controller (owned form of [`ControllerKind`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum ControllerSpec {
    /// Binary Action Search (Algorithm 2).
    Bas,
    /// Greedy over fixed actions, one row of action values per action.
    Discrete {
        /// The actions.
        actions: Vec<Vec<f32>>,
    },
    /// Greedy over `per_dim^n` evenly spaced actions of one combined approximator.
    Exhaustive {
        /// Actions per variable.
        per_dim: u16,
    },
    /// Adaptive Action Modification (Algorithm 1).
    Aam {
        /// Step-size factor `K > 1`.
        factor: f32,
        /// First step, in grid steps.
        initial_step: f32,
        /// Smallest step.
        min_step: f32,
        /// Largest step.
        max_step: f32,
    },
    /// Binary Action Search, one variable at a time ([`crate::search::SequentialSearch`]):
    /// two blocks per action variable. Appended last: postcard encodes the variant
    /// index, so every earlier blob keeps its meaning.
    BasSequential,
    /// Binary Action Search with value blocks of their own for every search level
    /// ([`ControllerKind::BasLevels`]); format version 3.
    BasLevels,
}

impl ControllerSpec {
    /// Value blocks of this controller over `actions`: what a basis must provide
    /// ([`ControllerKind::blocks`] for the loaded form).
    pub fn blocks(&self, actions: &[ActionSpec]) -> usize {
        let n = actions.len();
        match self {
            ControllerSpec::Bas | ControllerSpec::Aam { .. } => 1usize << n.min(MAX_ACTION_VARS),
            ControllerSpec::Discrete { actions } => actions.len(),
            ControllerSpec::Exhaustive { .. } => 1,
            ControllerSpec::BasSequential => 2 * n.min(MAX_ACTION_VARS),
            ControllerSpec::BasLevels => {
                let steps = actions.iter().map(|a| usize::from(a.bits)).max();
                steps.unwrap_or(0) << n.min(MAX_ACTION_VARS)
            }
        }
    }
}

/// Everything a blob holds, owned: what the trainer builds and `inspect` shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicySpec {
    /// Plant name.
    pub domain: String,
    /// Number of state variables.
    pub state_dim: u8,
    /// Discount factor.
    pub discount: f32,
    /// Math kernel.
    pub kernel: MathKernel,
    /// Action variables.
    pub actions: Vec<ActionSpec>,
    /// `(offset, scale)` per basis input.
    pub normalise: Vec<(f32, f32)>,
    /// Basis.
    pub basis: BasisSpec,
    /// Controller.
    pub controller: ControllerSpec,
    /// Weights, block after block (empty for trees).
    pub weights: Vec<f32>,
}

/// Byte buffers a [`Body`] borrows while it is encoded.
#[derive(Clone, Debug)]
pub(super) struct Buffers {
    skews: Vec<Vec<u8>>,
    normalise: Vec<u8>,
    levels: Vec<u8>,
    exponents: Vec<u8>,
    roots: Vec<u8>,
    nodes: Vec<u8>,
    grid: Vec<u8>,
    leaves: Vec<u8>,
    discrete: Vec<u8>,
    weights: Vec<u8>,
}

/// A policy's arrays in their wire layout, in memory and checked: what its blob decodes
/// to, without the encoding and the CRC. The trainer values the policy it is fitting
/// through one at every iteration; a blob of 90 MB would be written and read each time.
#[derive(Clone, Debug)]
pub struct PolicyImage {
    spec: PolicySpec,
    buffers: Buffers,
    /// What the check found (`inputs`, `blocks`, `tree_depths` of the [`Policy`]).
    checked: (usize, usize, u32),
}

impl PolicyImage {
    /// The image of `spec`, refusing what [`PolicySpec::to_blob`] refuses.
    pub fn new_checked(spec: PolicySpec) -> Result<Self, LoadError> {
        let buffers = spec.buffers()?;
        let checked = {
            let p = Policy::from_body(spec.body(&buffers)?)?;
            (p.inputs, p.blocks, p.tree_depths)
        };
        Ok(PolicyImage {
            spec,
            buffers,
            checked,
        })
    }

    /// The policy, equal to `Policy::new_checked` of the spec's blob. Not checked again:
    /// the image cannot change after [`new_checked`](Self::new_checked).
    pub fn policy(&self) -> Result<Policy<'_>, LoadError> {
        let (inputs, blocks, tree_depths) = self.checked;
        Ok(Policy {
            body: self.spec.body(&self.buffers)?,
            inputs,
            blocks,
            tree_depths,
        })
    }

    /// The spec it was made from.
    pub fn spec(&self) -> &PolicySpec {
        &self.spec
    }
}

impl PolicySpec {
    /// Encodes the policy as a blob, refusing anything `Policy::new_checked` would
    /// reject (NaN weights, inconsistent shapes, ...).
    pub fn to_blob(&self) -> Result<Vec<u8>, LoadError> {
        let bufs = self.buffers()?;
        let body = self.body(&bufs)?;
        Policy::from_body(body.clone())?;
        let mut out = postcard::to_allocvec(&body)?;
        let crc = crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }

    pub(super) fn buffers(&self) -> Result<Buffers, LoadError> {
        let skews = self
            .actions
            .iter()
            .map(|a| match &a.skew {
                SkewSpec::Table { knots } => f32_bytes(knots),
                _ => Vec::new(),
            })
            .collect();
        let norm: Vec<f32> = self.normalise.iter().flat_map(|&(o, s)| [o, s]).collect();
        let (mut levels, mut exponents, mut roots, mut nodes) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut grid, mut leaf_bytes) = (Vec::new(), Vec::new());
        match &self.basis {
            BasisSpec::Rbf { levels: l, .. } => {
                levels = f32_bytes(&l.iter().flatten().copied().collect::<Vec<_>>());
            }
            BasisSpec::Poly { inputs, terms } => {
                for t in terms {
                    if t.len() != *inputs as usize {
                        return Err(LoadError::Monomial);
                    }
                    exponents.extend_from_slice(t);
                }
            }
            BasisSpec::Trees {
                roots: r, nodes: n, ..
            } => {
                roots = u32_bytes(r);
                nodes.reserve(n.len() * TREE_NODE_BYTES);
                for node in n {
                    nodes.extend_from_slice(&node.feature.unwrap_or(LEAF).to_le_bytes());
                    nodes.extend_from_slice(&[0, 0]);
                    nodes.extend_from_slice(&node.value.to_le_bytes());
                    let right = if node.feature.is_some() {
                        node.right
                    } else {
                        0
                    };
                    nodes.extend_from_slice(&right.to_le_bytes());
                }
            }
            BasisSpec::CompactTrees {
                index_bytes,
                grid: g,
                roots: r,
                splits,
                leaves,
                ..
            } => {
                roots = u32_bytes(r);
                grid = f32_bytes(
                    &g.iter()
                        .flat_map(|&(lo, step)| [lo, step])
                        .collect::<Vec<_>>(),
                );
                // `nodes` holds the splits.
                nodes.reserve(splits.len() * (3 + *index_bytes as usize));
                for sp in splits {
                    if sp.feature > COMPACT_FEATURE {
                        return Err(LoadError::TreeIndex);
                    }
                    let mut head = sp.feature;
                    if sp.left_leaf {
                        head |= COMPACT_LEFT_LEAF;
                    }
                    if sp.right_leaf {
                        head |= COMPACT_RIGHT_LEAF;
                    }
                    nodes.push(head);
                    nodes.extend_from_slice(&sp.threshold.to_le_bytes());
                    match index_bytes {
                        2 => {
                            let r = u16::try_from(sp.right).map_err(|_| LoadError::TreeIndex)?;
                            nodes.extend_from_slice(&r.to_le_bytes());
                        }
                        4 => nodes.extend_from_slice(&sp.right.to_le_bytes()),
                        _ => return Err(LoadError::TreeIndex),
                    }
                }
                leaf_bytes = match leaves {
                    CompactLeavesSpec::F32 { values } => f32_bytes(values),
                    CompactLeavesSpec::U16 { codes, .. } => {
                        codes.iter().flat_map(|c| c.to_le_bytes()).collect()
                    }
                };
            }
        }
        let discrete = match &self.controller {
            ControllerSpec::Discrete { actions } => {
                let n = self.actions.len();
                if actions.iter().any(|a| a.len() != n) {
                    return Err(LoadError::Controller);
                }
                f32_bytes(&actions.iter().flatten().copied().collect::<Vec<_>>())
            }
            _ => Vec::new(),
        };
        Ok(Buffers {
            skews,
            normalise: f32_bytes(&norm),
            levels,
            exponents,
            roots,
            nodes,
            grid,
            leaves: leaf_bytes,
            discrete,
            weights: f32_bytes(&self.weights),
        })
    }

    pub(super) fn body<'b>(&'b self, b: &'b Buffers) -> Result<Body<'b>, LoadError> {
        let mut actions = heapless::Vec::new();
        for (a, skew) in self.actions.iter().zip(&b.skews) {
            let skew = match &a.skew {
                SkewSpec::Linear => Skew::Linear,
                SkewSpec::Power { exponent } => Skew::Power(*exponent),
                SkewSpec::Table { .. } => {
                    Skew::Table(F32s::new_checked(skew).map_err(|_| LoadError::Skew)?)
                }
            };
            actions
                .push(ActionSpace::new(a.lo, a.hi, a.bits, skew)?)
                .map_err(|_| LoadError::ActionCount)?;
        }
        let basis = match &self.basis {
            BasisSpec::Rbf {
                constant,
                kernel,
                sigma,
                levels,
            } => {
                let counts: Vec<u8> = levels
                    .iter()
                    .map(|l| u8::try_from(l.len()).map_err(|_| LoadError::RbfGrid))
                    .collect::<Result<_, _>>()?;
                Basis::Rbf(Rbf::new(
                    *constant,
                    *kernel,
                    *sigma,
                    &counts,
                    F32s::new_checked(&b.levels)?,
                )?)
            }
            BasisSpec::Poly { inputs, .. } => Basis::Poly(Poly::new(*inputs, &b.exponents)),
            BasisSpec::Trees {
                inputs,
                trees_per_block,
                ..
            } => Basis::Trees(Trees::new(
                *inputs,
                *trees_per_block,
                U32s::new_checked(&b.roots)?,
                &b.nodes,
            )),
            BasisSpec::CompactTrees {
                inputs,
                trees_per_block,
                index_bytes,
                leaves,
                ..
            } => Basis::CompactTrees(CompactTrees::new(
                *inputs,
                *trees_per_block,
                *index_bytes,
                match leaves {
                    CompactLeavesSpec::F32 { .. } => LeafCode::F32,
                    &CompactLeavesSpec::U16 { offset, scale, .. } => {
                        LeafCode::U16 { offset, scale }
                    }
                },
                F32s::new_checked(&b.grid)?,
                U32s::new_checked(&b.roots)?,
                &b.nodes,
                &b.leaves,
            )),
        };
        let controller = match &self.controller {
            ControllerSpec::Bas => ControllerKind::Bas,
            ControllerSpec::Discrete { .. } => ControllerKind::Discrete {
                actions: F32s::new_checked(&b.discrete)?,
            },
            ControllerSpec::Exhaustive { per_dim } => {
                ControllerKind::Exhaustive { per_dim: *per_dim }
            }
            &ControllerSpec::Aam {
                factor,
                initial_step,
                min_step,
                max_step,
            } => ControllerKind::Aam {
                factor,
                initial_step,
                min_step,
                max_step,
            },
            ControllerSpec::BasSequential => ControllerKind::BasSequential,
            ControllerSpec::BasLevels => ControllerKind::BasLevels,
        };
        let state_dim = self.state_dim;
        Ok(Body {
            magic: MAGIC,
            version: required_version(&basis, &controller),
            domain: &self.domain,
            state_dim,
            discount: self.discount,
            kernel: self.kernel,
            actions,
            normalise: F32s::new_checked(&b.normalise).map_err(|_| LoadError::Normalisation)?,
            basis,
            controller,
            weights: F32s::new_checked(&b.weights)?,
        })
    }
}

impl Policy<'_> {
    /// The owned description of this policy: what `inspect` prints, and what the
    /// trainer edits to write a new blob.
    pub fn to_spec(&self) -> PolicySpec {
        let actions = self
            .actions()
            .iter()
            .map(|a| ActionSpec {
                lo: a.lo(),
                hi: a.hi(),
                bits: a.bits(),
                skew: match a.skew() {
                    Skew::Linear => SkewSpec::Linear,
                    Skew::Power(p) => SkewSpec::Power { exponent: p },
                    Skew::Table(t) => SkewSpec::Table {
                        knots: t.iter().collect(),
                    },
                },
            })
            .collect();
        let basis = match self.basis() {
            Basis::Rbf(r) => {
                let mut levels = Vec::new();
                let mut start = 0;
                for &c in r.counts() {
                    levels.push(r.levels().sub(start, c as usize).iter().collect());
                    start += c as usize;
                }
                BasisSpec::Rbf {
                    constant: r.constant(),
                    kernel: r.kernel(),
                    sigma: r.sigma(),
                    levels,
                }
            }
            Basis::Poly(p) => BasisSpec::Poly {
                inputs: p.inputs() as u8,
                terms: p
                    .exponents()
                    .chunks_exact(p.inputs().max(1))
                    .map(|t| t.to_vec())
                    .collect(),
            },
            Basis::Trees(t) => BasisSpec::Trees {
                inputs: t.inputs() as u8,
                trees_per_block: t.trees_per_block() as u16,
                roots: t.roots().iter().collect(),
                nodes: (0..t.node_count())
                    .map(|i| {
                        let TreeNode {
                            feature,
                            value,
                            right,
                        } = t.node(i);
                        TreeNodeSpec {
                            feature: (feature != LEAF).then_some(feature),
                            value,
                            right,
                        }
                    })
                    .collect(),
            },
            Basis::CompactTrees(t) => BasisSpec::CompactTrees {
                inputs: t.inputs() as u8,
                trees_per_block: t.trees_per_block() as u16,
                index_bytes: t.index_bytes() as u8,
                grid: (0..t.inputs())
                    .map(|i| (t.grid().get(2 * i), t.grid().get(2 * i + 1)))
                    .collect(),
                roots: t.roots().iter().collect(),
                splits: (0..t.split_count())
                    .map(|i| {
                        let s = t.split(i);
                        CompactSplitSpec {
                            feature: s.head & COMPACT_FEATURE,
                            threshold: s.threshold,
                            left_leaf: s.head & COMPACT_LEFT_LEAF != 0,
                            right_leaf: s.head & COMPACT_RIGHT_LEAF != 0,
                            right: s.right,
                        }
                    })
                    .collect(),
                leaves: match t.leaf_code() {
                    LeafCode::F32 => CompactLeavesSpec::F32 {
                        values: (0..t.leaf_count()).map(|i| t.leaf(i)).collect(),
                    },
                    LeafCode::U16 { offset, scale } => CompactLeavesSpec::U16 {
                        offset,
                        scale,
                        codes: (0..t.leaf_count()).map(|i| t.leaf_bits(i) as u16).collect(),
                    },
                },
            },
        };
        let controller = match *self.controller() {
            ControllerKind::Bas => ControllerSpec::Bas,
            ControllerKind::Discrete { actions } => ControllerSpec::Discrete {
                actions: actions
                    .iter()
                    .collect::<Vec<_>>()
                    .chunks_exact(self.actions().len().max(1))
                    .map(|c| c.to_vec())
                    .collect(),
            },
            ControllerKind::Exhaustive { per_dim } => ControllerSpec::Exhaustive { per_dim },
            ControllerKind::Aam {
                factor,
                initial_step,
                min_step,
                max_step,
            } => ControllerSpec::Aam {
                factor,
                initial_step,
                min_step,
                max_step,
            },
            ControllerKind::BasSequential => ControllerSpec::BasSequential,
            ControllerKind::BasLevels => ControllerSpec::BasLevels,
        };
        PolicySpec {
            domain: self.domain().into(),
            state_dim: self.state_dim() as u8,
            discount: self.discount(),
            kernel: self.kernel(),
            actions,
            normalise: (0..self.inputs())
                .filter_map(|i| self.normalisation(i))
                .collect(),
            basis,
            controller,
            weights: self.weights().iter().collect(),
        }
    }
}
