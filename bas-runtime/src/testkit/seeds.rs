//! The mutation test's and the fuzz corpus's seeds: one policy of every controller and
//! basis kind, 1 to 4 action variables, named, with pattern weights.

use std::string::String;
use std::vec;
use std::vec::Vec;

use super::{linear, pattern_weights};
use crate::basis::RbfKernel;
use crate::blob::{
    ActionSpec, BasisSpec, CompactLeavesSpec, CompactSplitSpec, ControllerSpec, PolicySpec,
    SkewSpec, TreeNodeSpec,
};
use crate::{MathKernel, Policy};

fn rbf(
    name: &str,
    state_dim: u8,
    actions: Vec<ActionSpec>,
    kernel: RbfKernel,
    math: MathKernel,
    per_input: usize,
    controller: ControllerSpec,
) -> (String, PolicySpec) {
    let searched = !matches!(controller, ControllerSpec::Discrete { .. });
    let inputs = state_dim as usize + if searched { actions.len() } else { 0 };
    let blocks = controller.blocks(&actions);
    let levels: Vec<Vec<f32>> = (0..inputs)
        .map(|_| {
            (0..per_input)
                .map(|k| -1.0 + 2.0 * k as f32 / (per_input - 1) as f32)
                .collect()
        })
        .collect();
    let features = per_input.pow(inputs as u32) + 1;
    let spec = PolicySpec {
        domain: name.into(),
        state_dim,
        discount: 0.95,
        kernel: math,
        actions,
        normalise: (0..inputs)
            .map(|i| (0.1 * i as f32, 1.0 + i as f32))
            .collect(),
        basis: BasisSpec::Rbf {
            constant: true,
            kernel,
            sigma: 0.7,
            levels,
        },
        controller,
        weights: pattern_weights(blocks * features),
    };
    (name.into(), spec)
}

/// The identity terms over `inputs`, a constant and `x0^2 x1 ...`.
fn terms(inputs: usize) -> Vec<Vec<u8>> {
    let mut t: Vec<Vec<u8>> = (0..inputs)
        .map(|i| (0..inputs).map(|j| u8::from(i == j)).collect())
        .collect();
    t.push(vec![0; inputs]);
    t.push((0..inputs).map(|j| if j == 0 { 2 } else { 1 }).collect());
    t
}

fn poly(name: &str, bits: &[u8], controller: ControllerSpec) -> (String, PolicySpec) {
    let n = bits.len();
    let searched = !matches!(controller, ControllerSpec::Discrete { .. });
    let inputs = n + if searched { n } else { 0 };
    let blocks = controller.blocks(
        &bits
            .iter()
            .map(|&b| linear(-1.0, 1.0, b))
            .collect::<Vec<_>>(),
    );
    let terms = terms(inputs);
    let spec = PolicySpec {
        domain: name.into(),
        state_dim: n as u8,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: bits.iter().map(|&b| linear(-1.0, 1.0, b)).collect(),
        normalise: vec![(0.0, 1.0); inputs],
        basis: BasisSpec::Poly {
            inputs: inputs as u8,
            terms: terms.clone(),
        },
        controller,
        weights: pattern_weights(blocks * terms.len()),
    };
    (name.into(), spec)
}

fn trees(name: &str, n_actions: usize, controller: ControllerSpec) -> (String, PolicySpec) {
    let searched = !matches!(controller, ControllerSpec::Discrete { .. });
    let inputs = 1 + if searched { n_actions } else { 0 };
    let actions: Vec<ActionSpec> = (0..n_actions)
        .map(|j| linear(-1.0, 1.0 + j as f32, 6))
        .collect();
    let blocks = controller.blocks(&actions);
    let split = |feature: u16, value: f32, right: u32| TreeNodeSpec {
        feature: Some(feature),
        value,
        right,
    };
    let leaf = |value: f32| TreeNodeSpec {
        feature: None,
        value,
        right: 0,
    };
    let (mut nodes, mut roots) = (Vec::new(), Vec::new());
    for b in 0..blocks {
        // A depth-3 tree then a single leaf, per block.
        roots.push(nodes.len() as u32);
        let s = nodes.len() as u32;
        let f = (b % inputs) as u16;
        nodes.push(split(f, 0.25, s + 4));
        nodes.push(split(0, -0.5, s + 3));
        nodes.push(leaf(b as f32));
        nodes.push(leaf(-(b as f32)));
        nodes.push(leaf(0.5));
        roots.push(nodes.len() as u32);
        nodes.push(leaf(0.1 * b as f32));
    }
    let spec = PolicySpec {
        domain: name.into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Fast,
        actions,
        normalise: vec![(0.0, 1.0); inputs],
        basis: BasisSpec::Trees {
            inputs: inputs as u8,
            trees_per_block: 2,
            roots,
            nodes,
        },
        controller,
        weights: vec![],
    };
    (name.into(), spec)
}

/// [`trees`]'s policies in the compact encoding (format 2): per block a tree of two
/// splits (the left child a split, the right a leaf) and a single leaf; `u16` leaf codes,
/// or `f32` leaves and 4-byte indices when `wide`.
fn compact_trees(
    name: &str,
    n_actions: usize,
    controller: ControllerSpec,
    wide: bool,
) -> (String, PolicySpec) {
    let (_, mut spec) = trees(name, n_actions, controller);
    let BasisSpec::Trees { inputs, .. } = spec.basis else {
        panic!("trees() writes a Trees basis")
    };
    let blocks = spec.controller.blocks(&spec.actions);
    let (mut splits, mut roots, mut values) = (Vec::new(), Vec::new(), Vec::new());
    for b in 0..blocks {
        roots.push(splits.len() as u32);
        let f = (b % inputs as usize) as u8;
        splits.push(CompactSplitSpec {
            feature: f,
            threshold: 40_000,
            left_leaf: false,
            right_leaf: true,
            right: 2,
        });
        splits.push(CompactSplitSpec {
            feature: 0,
            threshold: 16_000,
            left_leaf: true,
            right_leaf: true,
            right: 1,
        });
        values.extend([b as f32, -(b as f32), 0.5]);
        roots.push(splits.len() as u32);
        values.push(0.1 * b as f32);
    }
    let leaves = if wide {
        CompactLeavesSpec::F32 { values }
    } else {
        CompactLeavesSpec::U16 {
            offset: -4.0,
            scale: 8.0 / 65535.0,
            codes: values
                .iter()
                .map(|v| ((v + 4.0) / (8.0 / 65535.0)).round() as u16)
                .collect(),
        }
    };
    spec.domain = name.into();
    spec.basis = BasisSpec::CompactTrees {
        inputs,
        trees_per_block: 2,
        index_bytes: if wide { 4 } else { 2 },
        grid: vec![(-1.0, 2.0 / 65535.0); inputs as usize],
        roots,
        splits,
        leaves,
    };
    (name.into(), spec)
}

fn aam() -> ControllerSpec {
    ControllerSpec::Aam {
        factor: 2.0,
        initial_step: 4.0,
        min_step: 1.0,
        max_step: 64.0,
    }
}

/// One policy of every controller and basis kind, 1 to 4 action variables, by name:
/// the mutation test's seeds and the fuzz corpus's.
pub fn seeds() -> Vec<(String, PolicySpec)> {
    let pend = vec![linear(-50.0, 50.0, 8)];
    let mut out = vec![
        rbf(
            "rbf-distance-exact-bas",
            2,
            pend.clone(),
            RbfKernel::Distance,
            MathKernel::Exact,
            3,
            ControllerSpec::Bas,
        ),
        rbf(
            "rbf-gaussian-fast-bas",
            2,
            pend.clone(),
            RbfKernel::Gaussian,
            MathKernel::Fast,
            3,
            ControllerSpec::Bas,
        ),
        rbf(
            "rbf-distance-fast-bas-2d",
            1,
            vec![linear(-1.0, 1.0, 5), linear(0.0, 10.0, 3)],
            RbfKernel::Distance,
            MathKernel::Fast,
            2,
            ControllerSpec::Bas,
        ),
        rbf(
            "rbf-gaussian-exact-aam",
            1,
            pend.clone(),
            RbfKernel::Gaussian,
            MathKernel::Exact,
            4,
            aam(),
        ),
        rbf(
            "rbf-distance-exact-exhaustive",
            1,
            pend.clone(),
            RbfKernel::Distance,
            MathKernel::Exact,
            4,
            ControllerSpec::Exhaustive { per_dim: 9 },
        ),
        rbf(
            "rbf-gaussian-exact-discrete",
            2,
            pend.clone(),
            RbfKernel::Gaussian,
            MathKernel::Exact,
            3,
            ControllerSpec::Discrete {
                actions: vec![vec![-50.0], vec![0.0], vec![50.0]],
            },
        ),
        poly("poly-bas-1d", &[6], ControllerSpec::Bas),
        poly("poly-bas-2d", &[5, 3], ControllerSpec::Bas),
        poly("poly-bas-3d", &[3, 2, 4], ControllerSpec::Bas),
        poly("poly-bas-4d", &[4, 4, 2, 1], ControllerSpec::Bas),
        poly(
            "poly-exhaustive-1d",
            &[8],
            ControllerSpec::Exhaustive { per_dim: 33 },
        ),
        poly(
            "poly-exhaustive-2d",
            &[8, 8],
            ControllerSpec::Exhaustive { per_dim: 5 },
        ),
        poly(
            "poly-discrete-1d",
            &[8],
            ControllerSpec::Discrete {
                actions: vec![vec![-1.0], vec![0.0], vec![1.0]],
            },
        ),
        poly(
            "poly-discrete-2d",
            &[8, 8],
            ControllerSpec::Discrete {
                actions: vec![vec![-1.0, 1.0], vec![0.5, -0.5]],
            },
        ),
        poly("poly-seq-3d", &[3, 2, 4], ControllerSpec::BasSequential),
        trees("trees-seq-2d", 2, ControllerSpec::BasSequential),
        rbf(
            "rbf-gaussian-exact-seq-2d",
            1,
            vec![linear(-1.0, 1.0, 5), linear(0.0, 10.0, 3)],
            RbfKernel::Gaussian,
            MathKernel::Exact,
            2,
            ControllerSpec::BasSequential,
        ),
        poly("poly-aam-1d", &[8], aam()),
        poly("poly-aam-3d", &[8, 4, 24], aam()),
        trees("trees-bas-1d", 1, ControllerSpec::Bas),
        trees("trees-bas-2d", 2, ControllerSpec::Bas),
        trees(
            "trees-discrete",
            1,
            ControllerSpec::Discrete {
                actions: vec![vec![-1.0], vec![1.0]],
            },
        ),
        trees(
            "trees-exhaustive",
            1,
            ControllerSpec::Exhaustive { per_dim: 7 },
        ),
        trees("trees-aam", 1, aam()),
        compact_trees("compact-trees-bas-1d", 1, ControllerSpec::Bas, false),
        compact_trees("compact-trees-bas-2d", 2, ControllerSpec::Bas, true),
        compact_trees(
            "compact-trees-discrete",
            1,
            ControllerSpec::Discrete {
                actions: vec![vec![-1.0], vec![1.0]],
            },
            false,
        ),
        compact_trees(
            "compact-trees-exhaustive",
            1,
            ControllerSpec::Exhaustive { per_dim: 7 },
            true,
        ),
        compact_trees("compact-trees-aam", 1, aam(), false),
    ];
    // Skews: power law and table, and the most bits.
    let mut power = poly("poly-bas-power-skew", &[5, 24], ControllerSpec::Bas);
    power.1.actions[0].skew = SkewSpec::Power { exponent: 2.0 };
    power.1.actions[1].skew = SkewSpec::Power { exponent: 0.5 };
    out.push(power);
    let mut table = rbf(
        "rbf-gaussian-fast-table-skew",
        2,
        vec![linear(-50.0, 50.0, 10)],
        RbfKernel::Gaussian,
        MathKernel::Fast,
        3,
        ControllerSpec::Bas,
    );
    table.1.actions[0].skew = SkewSpec::Table {
        knots: vec![-50.0, -10.0, 0.0, 10.0, 50.0],
    };
    out.push(table);
    let mut table_aam = poly("poly-aam-table-skew", &[7], aam());
    table_aam.1.actions[0].skew = SkewSpec::Table {
        knots: vec![-1.0, -0.9, 0.0, 0.2, 1.0],
    };
    out.push(table_aam);
    out
}

/// [`seeds`] as blobs, each checked to load.
pub fn seed_blobs() -> Vec<(String, Vec<u8>)> {
    seeds()
        .into_iter()
        .map(|(name, spec)| {
            let blob = spec
                .to_blob()
                .unwrap_or_else(|e| panic!("seed {name} does not encode: {e:?}"));
            Policy::new_checked(&blob)
                .unwrap_or_else(|e| panic!("seed {name} does not load: {e:?}"));
            (name, blob)
        })
        .collect()
}
