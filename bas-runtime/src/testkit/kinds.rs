//! Small policies of every controller and basis kind whose decisions are known in
//! closed form (tracking a target, acting with the sign of the state), for the unit
//! tests.

use std::vec;
use std::vec::Vec;

use crate::basis::RbfKernel;
use crate::blob::{
    BasisSpec, CompactLeavesSpec, CompactSplitSpec, ControllerSpec, PolicySpec, SkewSpec,
    TreeNodeSpec,
};
use crate::MathKernel;

use super::{linear, pattern_weights};

/// The paper's pendulum architecture ([`firmware::pendulum`](super::firmware::pendulum)'s
/// BAS) with fixed [`pattern_weights`].
pub fn pendulum_bas(bits: u8, kernel: MathKernel) -> PolicySpec {
    let p = super::firmware::pendulum(bits, kernel, ControllerSpec::Bas, 0);
    PolicySpec {
        weights: pattern_weights(p.weights.len()),
        ..p
    }
}

/// Degree-one polynomial over the inputs.
fn identity_terms(inputs: usize) -> Vec<Vec<u8>> {
    (0..inputs)
        .map(|i| (0..inputs).map(|j| u8::from(i == j)).collect())
        .collect()
}

/// A BAS policy over `n` action variables in `[-1, 1]` whose joint decision at each
/// step increases exactly the variables below the state's target for them: the search
/// ends at the grid action nearest the state.
pub fn tracking_bas(bits: &[u8]) -> PolicySpec {
    let n = bits.len();
    let inputs = 2 * n;
    let mut weights = Vec::new();
    for c in 0..(1 << n) {
        let mut w = vec![0.0f32; inputs];
        for j in 0..n {
            let sign = if c & (1 << j) != 0 { 1.0 } else { -1.0 };
            w[j] = sign;
            w[n + j] = -sign;
        }
        weights.extend(w);
    }
    PolicySpec {
        domain: "tracking".into(),
        state_dim: n as u8,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: bits.iter().map(|&b| linear(-1.0, 1.0, b)).collect(),
        normalise: vec![(0.0, 1.0); inputs],
        basis: BasisSpec::Poly {
            inputs: inputs as u8,
            terms: identity_terms(inputs),
        },
        controller: ControllerSpec::Bas,
        weights,
    }
}

/// An exhaustive policy over one action in `[-1, 1]` whose value `2 a s - a^2` peaks at
/// `a = s`.
pub fn tracking_exhaustive(per_dim: u16) -> PolicySpec {
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: vec![linear(-1.0, 1.0, 8)],
        normalise: vec![(0.0, 1.0); 2],
        basis: BasisSpec::Poly {
            inputs: 2,
            terms: vec![vec![1, 1], vec![0, 2]],
        },
        controller: ControllerSpec::Exhaustive { per_dim },
        weights: vec![2.0, -1.0],
    }
}

/// Three actions {-1, 0, 1}; block values `-s, 0.1, s`: act with the sign of the state.
pub fn sign_discrete() -> PolicySpec {
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: vec![linear(-1.0, 1.0, 8)],
        normalise: vec![(0.0, 1.0)],
        basis: BasisSpec::Poly {
            inputs: 1,
            terms: vec![vec![0], vec![1]],
        },
        controller: ControllerSpec::Discrete {
            actions: vec![vec![-1.0], vec![0.0], vec![1.0]],
        },
        weights: vec![0.0, -1.0, 0.1, 0.0, 0.0, 1.0],
    }
}

/// AAM whose decision is "increase" exactly when the state is positive.
pub fn sign_aam() -> PolicySpec {
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: vec![linear(-1.0, 1.0, 8)],
        normalise: vec![(0.0, 1.0); 2],
        basis: BasisSpec::Poly {
            inputs: 2,
            terms: vec![vec![1, 0]],
        },
        controller: ControllerSpec::Aam {
            factor: 2.0,
            initial_step: 4.0,
            min_step: 1.0,
            max_step: 64.0,
        },
        weights: vec![-1.0, 1.0],
    }
}

/// BAS with trees over `(s, a)`: block 1 (increase) is worth more when `a < 0.25`,
/// block 0 otherwise, so the search converges to 0.25 whatever the state.
pub fn tracking_trees() -> PolicySpec {
    // Two trees per block, the second a constant leaf, to exercise averaging.
    let split = |right| TreeNodeSpec {
        feature: Some(1),
        value: 0.0,
        right,
    };
    let leaf = |value| TreeNodeSpec {
        feature: None,
        value,
        right: 0,
    };
    let mut nodes = Vec::new();
    let mut roots = Vec::new();
    for block in 0..2 {
        roots.push(nodes.len() as u32);
        let start = nodes.len() as u32;
        let mut s = split(start + 2);
        s.value = 0.25;
        nodes.push(s);
        nodes.push(leaf(if block == 1 { 1.0 } else { 0.0 }));
        nodes.push(leaf(if block == 1 { 0.0 } else { 1.0 }));
        roots.push(nodes.len() as u32);
        nodes.push(leaf(0.5));
    }
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Fast,
        actions: vec![linear(-1.0, 1.0, 6)],
        normalise: vec![(0.0, 1.0); 2],
        basis: BasisSpec::Trees {
            inputs: 2,
            trees_per_block: 2,
            roots,
            nodes,
        },
        controller: ControllerSpec::Bas,
        weights: vec![],
    }
}

/// [`tracking_trees`]'s decisions from compact trees: per block a tree of three splits
/// (both children of the root are splits, so the walk's leaf arithmetic is used) and a
/// single leaf, with `u16` leaf codes, or `f32` leaves when `f32_leaves`, and 4-byte
/// indices when `wide`.
pub fn tracking_compact_trees(f32_leaves: bool, wide: bool) -> PolicySpec {
    let split = |feature, threshold, left_leaf, right_leaf, right| CompactSplitSpec {
        feature,
        threshold,
        left_leaf,
        right_leaf,
        right,
    };
    let mut splits = Vec::new();
    let mut roots = Vec::new();
    let mut values = Vec::new();
    for block in 0..2 {
        roots.push(splits.len() as u32);
        // a < 0.25 (code 1 of input 1's grid), then s < 0 or a < 0.75.
        splits.push(split(1, 1, false, false, 2));
        splits.push(split(0, 1, true, true, 1));
        splits.push(split(1, 3, true, true, 3));
        values.extend(if block == 1 {
            [1.0, 0.5, 0.0, 0.0]
        } else {
            [0.0, 0.0, 1.0, 0.5]
        });
        roots.push(splits.len() as u32);
        values.push(0.5);
    }
    let leaves = if f32_leaves {
        CompactLeavesSpec::F32 { values }
    } else {
        CompactLeavesSpec::U16 {
            offset: 0.0,
            scale: 0.5,
            codes: values.iter().map(|v| (v * 2.0) as u16).collect(),
        }
    };
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Fast,
        actions: vec![linear(-1.0, 1.0, 6)],
        normalise: vec![(0.0, 1.0); 2],
        basis: BasisSpec::CompactTrees {
            inputs: 2,
            trees_per_block: 2,
            index_bytes: if wide { 4 } else { 2 },
            grid: vec![(-1.0, 1.0), (0.0, 0.25)],
            roots,
            splits,
            leaves,
        },
        controller: ControllerSpec::Bas,
        weights: vec![],
    }
}

/// A skewed action space, Gaussian kernel, and the fast kernel.
pub fn skewed_rbf() -> PolicySpec {
    let mut p = pendulum_bas(10, MathKernel::Fast);
    p.actions[0].skew = SkewSpec::Table {
        knots: vec![-50.0, -10.0, 0.0, 10.0, 50.0],
    };
    if let BasisSpec::Rbf { kernel, .. } = &mut p.basis {
        *kernel = RbfKernel::Gaussian;
    }
    p
}

/// Sequential BAS over `n` action variables in `[-1, 1]` whose decision about variable
/// `j` is "increase" exactly when the state's target for it lies above its current value
/// (block `2j + 1` is worth `s_j - a_j`, block `2j` the opposite): the search ends at the
/// grid action nearest the state.
pub fn tracking_sequential(bits: &[u8]) -> PolicySpec {
    let n = bits.len();
    let inputs = 2 * n;
    let mut weights = Vec::new();
    for b in 0..2 * n {
        let (j, sign) = (b / 2, if b % 2 == 1 { 1.0 } else { -1.0 });
        let mut w = vec![0.0f32; inputs];
        w[j] = sign;
        w[n + j] = -sign;
        weights.extend(w);
    }
    PolicySpec {
        controller: ControllerSpec::BasSequential,
        weights,
        ..tracking_bas(bits)
    }
}

/// Sequential BAS with trees over `(s, a0, a1)`: block `2j + 1` (increase `a_j`) is worth
/// more while `a_j` is below `targets[j]`, so the search converges to the targets.
pub fn tracking_trees_sequential(targets: [f32; 2], bits: u8) -> PolicySpec {
    let mut nodes = Vec::new();
    let mut roots = Vec::new();
    for block in 0..4usize {
        let j = block / 2;
        let inc = block % 2 == 1;
        let start = nodes.len() as u32;
        roots.push(start);
        nodes.push(TreeNodeSpec {
            feature: Some(1 + j as u16),
            value: targets[j],
            right: start + 2,
        });
        for below in [true, false] {
            nodes.push(TreeNodeSpec {
                feature: None,
                value: if below == inc { 1.0 } else { 0.0 },
                right: 0,
            });
        }
    }
    PolicySpec {
        domain: "tracking".into(),
        state_dim: 1,
        discount: 0.9,
        kernel: MathKernel::Exact,
        actions: vec![linear(-1.0, 1.0, bits), linear(-1.0, 1.0, bits)],
        normalise: vec![(0.0, 1.0); 3],
        basis: BasisSpec::Trees {
            inputs: 3,
            trees_per_block: 1,
            roots,
            nodes,
        },
        controller: ControllerSpec::BasSequential,
        weights: vec![],
    }
}

/// [`tracking_bas`] with blocks per level (`bas-levels`): every level tracks the state's
/// targets, except that level 0 always decreases every variable (its "increase" blocks
/// have the negated weights), so the search ends at the grid action nearest the target
/// within the lower half of each range.
pub fn tracking_levels(bits: &[u8]) -> PolicySpec {
    let plain = tracking_bas(bits);
    let n = bits.len();
    let group = plain.weights.len();
    let steps = usize::from(*bits.iter().max().unwrap());
    let mut weights = Vec::with_capacity(group * steps);
    // Level 0: every choice has the weights of block 0 (decrease every variable), and
    // ties go to the lowest block.
    for _ in 0..(1usize << n) {
        weights.extend_from_slice(&plain.weights[..group >> n]);
    }
    for _ in 1..steps {
        weights.extend_from_slice(&plain.weights);
    }
    PolicySpec {
        controller: ControllerSpec::BasLevels,
        weights,
        ..plain
    }
}

/// One policy of every kind.
pub fn all() -> Vec<PolicySpec> {
    let mut power = tracking_bas(&[5, 3]);
    power.actions[1].skew = SkewSpec::Power { exponent: 2.0 };
    vec![
        pendulum_bas(8, MathKernel::Exact),
        skewed_rbf(),
        tracking_bas(&[6]),
        power,
        tracking_exhaustive(33),
        sign_discrete(),
        sign_aam(),
        tracking_trees(),
        tracking_compact_trees(false, false),
        tracking_compact_trees(true, true),
        tracking_sequential(&[4, 6]),
        tracking_trees_sequential([0.25, -0.5], 5),
        tracking_levels(&[5, 3]),
    ]
}
