#![allow(clippy::indexing_slicing, clippy::unwrap_used)]

use super::*;
use crate::blob::{BasisSpec, PolicySpec};
use crate::greedy::LinearValues;
use crate::testkit;
use crate::Policy;
extern crate std;
use std::vec::Vec;

/// The plain RBF features as first written: every centre's distance summed from
/// scratch, `exp(-r / (2 sigma^2))`.
fn rbf_reference(r: &Rbf<'_>, z: &[f32], kernel: MathKernel) -> Vec<f32> {
    let mut out = Vec::new();
    if r.constant {
        out.push(1.0);
    }
    let counts = r.counts();
    let n = counts.len();
    let mut start = [0usize; MAX_INPUTS];
    let mut acc = 0usize;
    for (s, &c) in start.iter_mut().zip(counts) {
        *s = acc;
        acc += c as usize;
    }
    let two_s2 = 2.0 * r.sigma * r.sigma;
    let mut idx = [0u8; MAX_INPUTS];
    for _ in 0..r.centres() {
        let mut r2 = 0.0f32;
        for ((&x, &s), &i) in z.iter().zip(&start).zip(&idx).take(n) {
            let d = x - r.levels.get(s + i as usize);
            r2 += d * d;
        }
        let rr = match r.kernel {
            RbfKernel::Distance => kernel.sqrt(r2),
            RbfKernel::Gaussian => r2,
        };
        out.push(kernel.exp(-rr / two_s2));
        for (i, &c) in idx.iter_mut().zip(counts).rev() {
            *i += 1;
            if *i < c {
                break;
            }
            *i = 0;
        }
    }
    out
}

fn specs() -> Vec<PolicySpec> {
    let mut v = testkit::all();
    let mut grid = testkit::pendulum_bas(8, MathKernel::Fast);
    if let BasisSpec::Rbf { levels, .. } = &mut grid.basis {
        *levels = std::vec![
            std::vec![-1.0, -0.5, 0.0, 0.5, 1.0],
            std::vec![-0.7, 0.7],
            std::vec![-1.0, -0.3, 0.2, 0.4, 0.6, 0.8, 1.0],
        ];
    }
    grid.weights = (0..2 * 71)
        .map(|i| ((i * 13 % 17) as f32 - 8.0) * 0.07)
        .collect();
    v.push(grid.clone());
    // More levels than SQ_CAP: the direct path.
    if let BasisSpec::Rbf { levels, .. } = &mut grid.basis {
        *levels = (0..3)
            .map(|i| {
                (0..12)
                    .map(|l| (l as f32 - 5.5) * (0.2 + 0.05 * i as f32))
                    .collect()
            })
            .collect();
    }
    grid.weights = (0..2 * 1729)
        .map(|i| ((i * 13 % 17) as f32 - 8.0) * 0.07)
        .collect();
    v.push(grid);
    v
}

fn points(inputs: usize) -> Vec<Vec<f32>> {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    (0..64)
        .map(|_| {
            (0..inputs)
                .map(|_| {
                    seed = seed
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((seed >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
                })
                .collect()
        })
        .collect()
}

#[test]
fn rbf_features_keep_their_bits() {
    for spec in specs() {
        let blob = spec.to_blob().unwrap();
        let p = Policy::new_checked(&blob).unwrap();
        let Basis::Rbf(r) = p.basis() else { continue };
        for z in points(p.inputs()) {
            let mut got = Vec::new();
            p.basis()
                .for_each_feature(&z, p.kernel(), |f| got.push(f.to_bits()));
            let want: Vec<u32> = rbf_reference(r, &z, p.kernel())
                .iter()
                .map(|f| f.to_bits())
                .collect();
            assert_eq!(got, want, "{z:?}");
        }
    }
}

#[test]
fn values_equal_linear_values() {
    // (flat, pass by pass) cached evaluations checked
    let mut cached_checked = [0, 0];
    for spec in specs() {
        let blob = spec.to_blob().unwrap();
        let p = Policy::new_checked(&blob).unwrap();
        if p.basis().features() == 0 {
            continue;
        }
        for z in points(p.inputs()) {
            let mut fast = std::vec![0f32; p.blocks()];
            p.basis().values(&z, p.kernel(), p.weights(), &mut fast);
            let mut phi = Vec::new();
            p.basis().for_each_feature(&z, p.kernel(), |f| phi.push(f));
            let mut slow = std::vec![0f32; p.blocks()];
            let mut acc = LinearValues::new(&mut slow, p.weights(), p.basis().features());
            for f in phi {
                acc.push(f);
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&slow), "{z:?}");
            // The per-decision cache, where it applies, gives the same bits too.
            let mut rows = RbfRows::new();
            if p.rbf_prepare(&mut rows) && p.rbf_rows(&z, &mut rows) {
                let mut cached = std::vec![0f32; p.blocks()];
                let x = z[p.inputs() - 1];
                assert!(rows.values(x, p.kernel(), p.weights(), &mut cached));
                assert_eq!(bits(&cached), bits(&slow), "{z:?}");
                cached_checked[usize::from(!rows.is_flat())] += 1;
            }
        }
    }
    assert!(
        cached_checked[0] > 100 && cached_checked[1] > 50,
        "{cached_checked:?}"
    );
}
#[test]
fn tree_block_rows_equal_block_values_row_by_row() {
    let mut walked = 0;
    for spec in specs() {
        let blob = spec.to_blob().unwrap();
        let p = Policy::new_checked(&blob).unwrap();
        let zs: Vec<f32> = points(p.inputs()).concat();
        let n = zs.len() / p.inputs();
        for b in 0..p.blocks() {
            let mut rows = std::vec![0f32; n];
            if !p.tree_block_rows(&zs, b, &mut rows) {
                assert!(p.basis().features() > 0, "a tree basis must walk");
                continue;
            }
            walked += 1;
            for (z, got) in zs.chunks_exact(p.inputs()).zip(&rows) {
                let mut one = std::vec![0f32; p.blocks()];
                p.block_values(z, &mut one);
                assert_eq!(got.to_bits(), one[b].to_bits(), "block {b} at {z:?}");
            }
        }
    }
    assert!(walked > 0);
}

/// Random legacy trees whose thresholds lie on a grid and whose leaves are codes,
/// rewritten in the compact encoding: every block value has the same bits.
#[test]
fn compact_trees_equal_the_same_trees_in_twelve_byte_nodes() {
    use crate::blob::{CompactLeavesSpec, CompactSplitSpec, TreeNodeSpec};
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let grid = [
        (-1.5f32, 3.0 / 65535.0),
        (-0.75, 1.0e-4),
        (-1.0, 2.0 / 255.0),
    ];
    let leaf_code = LeafCode::U16 {
        offset: -2.0,
        scale: 4.0 / 65535.0,
    };
    // (legacy nodes, their codes) of one random tree in pre-order.
    fn grow(
        next: &mut dyn FnMut() -> u64,
        depth: u32,
        grid: &[(f32, f32)],
        leaf_code: LeafCode,
        out: &mut Vec<(TreeNodeSpec, u16)>,
    ) {
        if depth > 7 || (depth > 0 && next() % 100 < 30) {
            let code = next() as u16;
            out.push((
                TreeNodeSpec {
                    feature: None,
                    value: leaf_code.value(code),
                    right: 0,
                },
                code,
            ));
            return;
        }
        let f = (next() % 3) as usize;
        let code = next() as u16;
        let at = out.len();
        let (lo, step) = grid[f];
        out.push((
            TreeNodeSpec {
                feature: Some(f as u16),
                value: grid_threshold(lo, step, code),
                right: 0,
            },
            code,
        ));
        grow(next, depth + 1, grid, leaf_code, out);
        out[at].0.right = out.len() as u32;
        grow(next, depth + 1, grid, leaf_code, out);
    }
    // Pre-order rewrite: returns (is a leaf, index inside the tree).
    fn rewrite(
        tree: &[(TreeNodeSpec, u16)],
        i: usize,
        splits: &mut Vec<CompactSplitSpec>,
        codes: &mut Vec<u16>,
        base: (usize, usize),
    ) -> (bool, u32) {
        let (node, code) = tree[i];
        let Some(feature) = node.feature else {
            codes.push(code);
            return (true, (codes.len() - 1 - base.1) as u32);
        };
        let s = splits.len();
        splits.push(CompactSplitSpec {
            feature: feature as u8,
            threshold: code,
            left_leaf: false,
            right_leaf: false,
            right: 0,
        });
        let (ll, _) = rewrite(tree, i + 1, splits, codes, base);
        let (rl, r) = rewrite(tree, node.right as usize, splits, codes, base);
        splits[s].left_leaf = ll;
        splits[s].right_leaf = rl;
        splits[s].right = r;
        (false, (s - base.0) as u32)
    }
    let (mut nodes, mut roots) = (Vec::new(), Vec::new());
    let (mut splits, mut codes, mut croots) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..2 * 7 {
        let mut tree = Vec::new();
        grow(&mut next, 0, &grid, leaf_code, &mut tree);
        if next() % 5 == 0 {
            tree.truncate(0);
            tree.push((
                TreeNodeSpec {
                    feature: None,
                    value: leaf_code.value(7),
                    right: 0,
                },
                7,
            ));
        }
        let base = nodes.len() as u32;
        roots.push(base);
        nodes.extend(tree.iter().map(|&(mut n, _)| {
            if n.feature.is_some() {
                n.right += base;
            }
            n
        }));
        croots.push(splits.len() as u32);
        let b = (splits.len(), codes.len());
        rewrite(&tree, 0, &mut splits, &mut codes, b);
    }
    let mut legacy = testkit::tracking_trees();
    legacy.normalise = std::vec![(0.0, 1.0); 3];
    legacy.actions.push(legacy.actions[0].clone());
    legacy.state_dim = 1;
    legacy.basis = BasisSpec::Trees {
        inputs: 3,
        trees_per_block: 7,
        roots: Vec::new(),
        nodes: Vec::new(),
    };
    // Two action variables: BAS has 4 blocks of 7 trees; use 2 blocks' worth twice.
    let (mut r4, mut n4, mut cr4, mut s4, mut c4) = (
        roots.clone(),
        nodes.clone(),
        croots.clone(),
        splits.clone(),
        codes.clone(),
    );
    for (r, c) in roots.iter().zip(&croots) {
        r4.push(r + nodes.len() as u32);
        cr4.push(c + splits.len() as u32);
    }
    n4.extend(nodes.iter().map(|&(mut n)| {
        if n.feature.is_some() {
            n.right += nodes.len() as u32;
        }
        n
    }));
    s4.extend(splits.iter().copied());
    c4.extend(codes.iter().copied());
    legacy.basis = BasisSpec::Trees {
        inputs: 3,
        trees_per_block: 7,
        roots: r4,
        nodes: n4,
    };
    let mut compact = legacy.clone();
    compact.basis = BasisSpec::CompactTrees {
        inputs: 3,
        trees_per_block: 7,
        index_bytes: 2,
        grid: grid.to_vec(),
        roots: cr4,
        splits: s4,
        leaves: CompactLeavesSpec::U16 {
            offset: -2.0,
            scale: 4.0 / 65535.0,
            codes: c4,
        },
    };
    let lb = legacy.to_blob().unwrap();
    let cb = compact.to_blob().unwrap();
    let (lp, cp) = (
        Policy::new_checked(&lb).unwrap(),
        Policy::new_checked(&cb).unwrap(),
    );
    assert_eq!((lp.format_version(), cp.format_version()), (1, 2));
    assert_eq!(lp.tree_depths(), cp.tree_depths());
    assert!(cb.len() * 2 < lb.len(), "{} vs {}", cb.len(), lb.len());
    let mut differ = 0;
    for z in points(3) {
        let mut a = std::vec![0f32; 4];
        let mut b = std::vec![0f32; 4];
        lp.block_values(&z, &mut a);
        cp.block_values(&z, &mut b);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b), "{z:?}");
        differ += usize::from(a[0] != a[1]);
    }
    assert!(differ > 10, "the trees should tell points apart: {differ}");
    assert_eq!(cp.to_spec(), compact);
    assert_eq!(cp.to_spec().to_blob().unwrap(), cb);
}
