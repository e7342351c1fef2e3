//! The firmware parity test's generated policies (`firmware/blobs/manifest.txt`, origin
//! `generated`): the committed blobs are these specs' bytes, so a builder here changes
//! only with `BAS_BLESS=1` and the blobs. The bicycle's, which need the trainer's
//! problem templates, stay in `tests/tests/it/firmware_parity.rs`.

use std::vec;
use std::vec::Vec;

use super::{linear, Rng};
use crate::basis::RbfKernel;
use crate::blob::{
    BasisSpec, CompactLeavesSpec, CompactSplitSpec, ControllerSpec, PolicySpec, TreeNodeSpec,
};
use crate::MathKernel;

/// Weights drawn uniformly from `[-1, 1)` (3 decimals) by [`Rng`] seeded with `seed`.
pub fn random_weights(seed: u64, n: usize) -> Vec<f32> {
    let mut r = Rng(seed);
    (0..n).map(|_| r.uniform(-1.0, 1.0)).collect()
}

/// The paper's pendulum architecture: a 3x3(x3) grid of the distance kernel plus a
/// constant, over (theta, omega[, force]).
pub fn pendulum(bits: u8, kernel: MathKernel, controller: ControllerSpec, seed: u64) -> PolicySpec {
    let with_action = !matches!(controller, ControllerSpec::Discrete { .. });
    let inputs = if with_action { 3 } else { 2 };
    let features = 1 + 3usize.pow(inputs as u32);
    let blocks = controller.blocks(&[linear(-50.0, 50.0, bits)]);
    let mut normalise = vec![(0.0, core::f32::consts::FRAC_PI_2), (0.0, 2.0)];
    if with_action {
        normalise.push((0.0, 50.0));
    }
    PolicySpec {
        domain: "pendulum".into(),
        state_dim: 2,
        discount: 0.95,
        kernel,
        actions: vec![linear(-50.0, 50.0, bits)],
        normalise,
        basis: BasisSpec::Rbf {
            constant: true,
            kernel: RbfKernel::Distance,
            sigma: 1.0,
            levels: vec![vec![-1.0, 0.0, 1.0]; inputs],
        },
        controller,
        weights: random_weights(seed, features * blocks),
    }
}

/// The double integrator's BAS policy over the paper's 12 monomials of (p, v, a).
pub fn double_integrator() -> PolicySpec {
    // 1, p, v, a, p^2 a, v^2 a, a^2, pv, pa, va, a^2 p, a^2 v
    let terms = vec![
        vec![0, 0, 0],
        vec![1, 0, 0],
        vec![0, 1, 0],
        vec![0, 0, 1],
        vec![2, 0, 1],
        vec![0, 2, 1],
        vec![0, 0, 2],
        vec![1, 1, 0],
        vec![1, 0, 1],
        vec![0, 1, 1],
        vec![1, 0, 2],
        vec![0, 1, 2],
    ];
    PolicySpec {
        domain: "double-integrator".into(),
        state_dim: 2,
        discount: 0.98,
        kernel: MathKernel::Exact,
        actions: vec![linear(-1.0, 1.0, 8)],
        normalise: vec![(0.0, 1.0); 3],
        basis: BasisSpec::Poly { inputs: 3, terms },
        controller: ControllerSpec::Bas,
        weights: random_weights(7, 24),
    }
}

/// A BAS tree ensemble over the car on the hill's (p, v, a): 10 trees per block, depth
/// up to 9 splits, as extremely randomised trees would grow.
pub fn car_trees() -> PolicySpec {
    fn grow(r: &mut Rng, depth: u32, nodes: &mut Vec<TreeNodeSpec>) {
        let split = depth < 3 || (depth < 9 && r.next() % 100 < 80);
        if !split {
            nodes.push(TreeNodeSpec {
                feature: None,
                value: r.uniform(-1.0, 1.0),
                right: 0,
            });
            return;
        }
        let at = nodes.len();
        nodes.push(TreeNodeSpec {
            feature: Some((r.next() % 3) as u16),
            value: r.uniform(-1.0, 1.0),
            right: 0,
        });
        grow(r, depth + 1, nodes);
        nodes[at].right = nodes.len() as u32;
        grow(r, depth + 1, nodes);
    }
    let mut r = Rng(11);
    let (mut roots, mut nodes) = (Vec::new(), Vec::new());
    for _ in 0..2 * 10 {
        roots.push(nodes.len() as u32);
        grow(&mut r, 0, &mut nodes);
    }
    PolicySpec {
        domain: "car-on-hill".into(),
        state_dim: 2,
        discount: 0.95,
        kernel: MathKernel::Exact,
        actions: vec![linear(-4.0, 4.0, 8)],
        normalise: vec![(0.0, 1.0), (0.0, 2.0), (0.0, 4.0)],
        basis: BasisSpec::Trees {
            inputs: 3,
            trees_per_block: 10,
            roots,
            nodes,
        },
        controller: ControllerSpec::Bas,
        weights: vec![],
    }
}

/// [`car_trees`]'s shape in the compact encoding (format 2): 10 trees per block grown
/// the same way, thresholds as random codes of `[-1, 1]` grids, `u16` leaf codes, so
/// the firmware walks the compact layout's implicit left children and leaf counts.
pub fn car_compact_trees() -> PolicySpec {
    car_compact_trees_of(ControllerSpec::Bas, 2, 10, 12)
}

/// Random compact trees over the car's inputs: `blocks` blocks of `per_block` trees for
/// `controller`, drawn from `seed`.
pub fn car_compact_trees_of(
    controller: ControllerSpec,
    blocks: usize,
    per_block: u16,
    seed: u64,
) -> PolicySpec {
    fn grow(
        r: &mut Rng,
        depth: u32,
        splits: &mut Vec<CompactSplitSpec>,
        codes: &mut Vec<u16>,
        base: (usize, usize),
    ) -> (bool, u32) {
        let split = depth < 3 || (depth < 9 && r.next() % 100 < 80);
        if !split {
            codes.push(r.next() as u16);
            return (true, (codes.len() - 1 - base.1) as u32);
        }
        let s = splits.len();
        splits.push(CompactSplitSpec {
            feature: (r.next() % 3) as u8,
            threshold: r.next() as u16,
            left_leaf: false,
            right_leaf: false,
            right: 0,
        });
        let (left_leaf, _) = grow(r, depth + 1, splits, codes, base);
        let (right_leaf, right) = grow(r, depth + 1, splits, codes, base);
        splits[s].left_leaf = left_leaf;
        splits[s].right_leaf = right_leaf;
        splits[s].right = right;
        (false, (s - base.0) as u32)
    }
    let mut r = Rng(seed);
    let (mut roots, mut splits, mut codes) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..blocks * usize::from(per_block) {
        roots.push(splits.len() as u32);
        let base = (splits.len(), codes.len());
        grow(&mut r, 0, &mut splits, &mut codes, base);
    }
    let step = 2.0 / 65535.0;
    PolicySpec {
        basis: BasisSpec::CompactTrees {
            inputs: 3,
            trees_per_block: per_block,
            index_bytes: 2,
            grid: vec![(-1.0, step); 3],
            roots,
            splits,
            leaves: CompactLeavesSpec::U16 {
                offset: -1.0,
                scale: step,
                codes,
            },
        },
        controller,
        ..car_trees()
    }
}

/// Sequential BAS trees over the bicycle's 4 states and 2 actions: 4 blocks of 5 trees.
pub fn bicycle_trees_sequential() -> PolicySpec {
    let mut p = car_trees();
    let mut r = Rng(13);
    let (mut roots, mut nodes) = (Vec::new(), Vec::new());
    fn grow(r: &mut Rng, depth: u32, nodes: &mut Vec<TreeNodeSpec>) {
        if depth >= 2 && (depth >= 7 || r.next() % 100 < 30) {
            nodes.push(TreeNodeSpec {
                feature: None,
                value: r.uniform(-1.0, 1.0),
                right: 0,
            });
            return;
        }
        let at = nodes.len();
        nodes.push(TreeNodeSpec {
            feature: Some((r.next() % 6) as u16),
            value: r.uniform(-1.0, 1.0),
            right: 0,
        });
        grow(r, depth + 1, nodes);
        nodes[at].right = nodes.len() as u32;
        grow(r, depth + 1, nodes);
    }
    for _ in 0..4 * 5 {
        roots.push(nodes.len() as u32);
        grow(&mut r, 0, &mut nodes);
    }
    p.domain = "bicycle".into();
    p.state_dim = 4;
    p.actions = vec![linear(-2.0, 2.0, 6), linear(-0.02, 0.02, 6)];
    p.normalise = vec![
        (0.0, 0.2),
        (0.0, 2.0),
        (0.0, 1.4),
        (0.0, 8.0),
        (0.0, 2.0),
        (0.0, 0.02),
    ];
    p.basis = BasisSpec::Trees {
        inputs: 6,
        trees_per_block: 5,
        roots,
        nodes,
    };
    p.controller = ControllerSpec::BasSequential;
    p
}
