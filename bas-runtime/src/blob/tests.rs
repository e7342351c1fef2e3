#![allow(clippy::indexing_slicing, clippy::unwrap_used, clippy::panic)]

use super::*;
use crate::testkit;
use crate::LoadError;
extern crate std;
use std::vec;
use std::vec::Vec;

/// The parts of a compact tree basis, to edit in tests.
#[allow(clippy::type_complexity)]
fn cs(
    b: &mut BasisSpec,
) -> (
    &mut Vec<CompactSplitSpec>,
    &mut Vec<u32>,
    &mut Vec<(f32, f32)>,
    &mut u8,
    &mut CompactLeavesSpec,
) {
    match b {
        BasisSpec::CompactTrees {
            splits,
            roots,
            grid,
            index_bytes,
            leaves,
            ..
        } => (splits, roots, grid, index_bytes, leaves),
        _ => panic!("not compact trees"),
    }
}

/// Encodes without validating, so tests can build blobs that loading must reject.
fn encode_unchecked(spec: &PolicySpec, tweak: impl FnOnce(&mut Body<'_>)) -> Vec<u8> {
    let bufs = spec.buffers().unwrap();
    let mut body = spec.body(&bufs).unwrap();
    tweak(&mut body);
    let mut out = postcard::to_allocvec(&body).unwrap();
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

#[test]
fn normalisation_past_the_end_is_none() {
    let blob = crate::example_blob();
    let p = Policy::new_checked(&blob).unwrap();
    assert_eq!(p.inputs(), 3);
    assert_eq!(p.normalisation(1), Some((0.0, 2.0)));
    assert_eq!(p.normalisation(3), None);
    assert_eq!(p.normalisation(usize::MAX), None);
}

#[test]
fn every_kind_round_trips() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        let policy = Policy::new_checked(&blob).unwrap();
        assert_eq!(policy.to_spec(), spec);
        assert_eq!(policy.to_spec().to_blob().unwrap(), blob);
    }
}

#[test]
fn an_image_is_the_policy_its_blob_loads_as() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        let image = PolicyImage::new_checked(spec.clone()).unwrap();
        assert_eq!(image.policy().unwrap(), Policy::new_checked(&blob).unwrap());
        assert_eq!(image.spec(), &spec);
    }
    // What the writer refuses, the image refuses, with the same error.
    let mut bad = crate::testkit::all().remove(0);
    bad.weights[0] = f32::NAN;
    assert_eq!(
        PolicyImage::new_checked(bad.clone()).unwrap_err(),
        bad.to_blob().unwrap_err()
    );
}

#[test]
fn values_from_any_block_are_those_of_all_blocks() {
    // Every kind, and compact trees over two blocks read from block 1 (the sequential
    // search's and the per-level query's path).
    let mut specs = testkit::all();
    let mut seq = testkit::tracking_compact_trees(false, false);
    seq.controller = ControllerSpec::BasSequential;
    specs.push(seq);
    for spec in specs {
        let blob = spec.to_blob().unwrap();
        let p = Policy::new_checked(&blob).unwrap();
        let z: Vec<f32> = (0..p.inputs()).map(|i| 0.3 - 0.2 * i as f32).collect();
        let mut all = vec![0f32; p.blocks()];
        p.block_values(&z, &mut all);
        for first in 0..p.blocks() {
            let mut part = vec![0f32; p.blocks() - first];
            p.block_values_from(&z, first, &mut part);
            assert_eq!(
                part.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                all[first..].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{} from block {first}",
                spec.domain
            );
            let mut leaves = [0f32; 8];
            let n = p.tree_values(&z, first, &mut leaves);
            if n > 0 {
                let mean = leaves[..n].iter().sum::<f32>() / n as f32;
                assert!(
                    (mean - all[first]).abs() < 1e-6,
                    "{} block {first}",
                    spec.domain
                );
            }
        }
    }
}

#[test]
fn committed_example_blob_still_loads_and_matches() {
    // The blob the doc examples include is the writer's output: if the format
    // changes, this fails until FORMAT_VERSION and the file are updated together.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/example.bas");
    let fresh = crate::example_blob();
    if std::env::var_os("BAS_BLESS").is_some() {
        std::fs::write(path, &fresh).unwrap();
    }
    let committed = std::fs::read(path).unwrap();
    assert_eq!(committed, fresh);
    Policy::new_checked(&committed).unwrap();
}

#[test]
fn every_single_bit_flip_is_rejected() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        for i in 0..blob.len() * 8 {
            let mut b = blob.clone();
            b[i / 8] ^= 1 << (i % 8);
            assert!(
                Policy::new_checked(&b).is_err(),
                "{} flip of bit {i} accepted",
                spec.domain
            );
        }
    }
}

#[test]
fn every_truncation_is_rejected() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        for n in 0..blob.len() {
            assert!(Policy::new_checked(&blob[..n]).is_err(), "prefix {n}");
        }
        let mut longer = blob.clone();
        longer.push(0);
        assert!(Policy::new_checked(&longer).is_err());
    }
}

#[test]
fn header_errors() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    assert_eq!(Policy::new_checked(b"").unwrap_err(), LoadError::Truncated);
    assert_eq!(
        Policy::new_checked(b"BAS").unwrap_err(),
        LoadError::Truncated
    );
    assert_eq!(
        Policy::new_checked(b"XASP\x01").unwrap_err(),
        LoadError::BadMagic
    );
    let mut newer = blob.clone();
    newer[4] = (FORMAT_VERSION + 1) as u8;
    assert_eq!(
        Policy::new_checked(&newer).unwrap_err(),
        LoadError::UnsupportedVersion
    );
    // Each basis has exactly one version: 1 for the format-1 kinds, 2 for compact
    // trees; the other number, under a valid checksum, is refused.
    let v2 = encode_unchecked(&testkit::pendulum_bas(8, MathKernel::Exact), |b| {
        b.version = 2
    });
    assert_eq!(
        Policy::new_checked(&v2).unwrap_err(),
        LoadError::UnsupportedVersion
    );
    let compact = testkit::tracking_compact_trees(false, false);
    assert_eq!(compact.to_blob().unwrap()[4], 2);
    let v1 = encode_unchecked(&compact, |b| b.version = 1);
    assert_eq!(
        Policy::new_checked(&v1).unwrap_err(),
        LoadError::UnsupportedVersion
    );
    // Blocks per level: version 3, with any basis; every other number refused.
    let levels = testkit::tracking_levels(&[3]);
    assert_eq!(levels.to_blob().unwrap()[4], 3);
    for v in [1, 2] {
        let old = encode_unchecked(&levels, |b| b.version = v);
        assert_eq!(
            Policy::new_checked(&old).unwrap_err(),
            LoadError::UnsupportedVersion
        );
    }
    let v3 = encode_unchecked(&testkit::pendulum_bas(8, MathKernel::Exact), |b| {
        b.version = 3
    });
    assert_eq!(
        Policy::new_checked(&v3).unwrap_err(),
        LoadError::UnsupportedVersion
    );
    let mut bad = blob.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0x80;
    assert_eq!(Policy::new_checked(&bad).unwrap_err(), LoadError::Checksum);
    // Valid checksum over bytes that are not a body.
    let mut junk = Vec::from(&blob[..6]);
    junk.extend_from_slice(&[0xff; 3]);
    let crc = crc32(&junk);
    junk.extend_from_slice(&crc.to_le_bytes());
    assert!(matches!(
        Policy::new_checked(&junk).unwrap_err(),
        LoadError::Malformed | LoadError::Truncated
    ));
    // Valid body, then an extra byte under the checksum.
    let mut trailing = Vec::from(&blob[..blob.len() - 4]);
    trailing.push(0);
    let crc = crc32(&trailing);
    trailing.extend_from_slice(&crc.to_le_bytes());
    assert_eq!(
        Policy::new_checked(&trailing).unwrap_err(),
        LoadError::TrailingBytes
    );
}

#[test]
fn field_errors() {
    use crate::testkit::*;
    let pend = pendulum_bas(8, MathKernel::Exact);
    let check = |spec: &PolicySpec, tweak: &dyn Fn(&mut PolicySpec), want: LoadError| {
        let mut s = spec.clone();
        tweak(&mut s);
        assert_eq!(s.to_blob().unwrap_err(), want, "writer");
        // And the loader, for the cases the writer can express.
        let bufs = s.buffers();
        if let Ok(bufs) = bufs {
            if let Ok(body) = s.body(&bufs) {
                let blob = encode_unchecked(&s, |_| {});
                let _ = body;
                assert_eq!(Policy::new_checked(&blob).unwrap_err(), want, "loader");
            }
        }
    };
    check(&pend, &|s| s.domain.clear(), LoadError::DomainName);
    check(&pend, &|s| s.domain = "x".repeat(33), LoadError::DomainName);
    check(&pend, &|s| s.state_dim = 0, LoadError::StateDim);
    check(&pend, &|s| s.state_dim = 13, LoadError::StateDim);
    check(&pend, &|s| s.discount = 1.5, LoadError::Discount);
    check(&pend, &|s| s.discount = f32::NAN, LoadError::Discount);
    check(&pend, &|s| s.actions.clear(), LoadError::ActionCount);
    check(&pend, &|s| s.actions[0].hi = -60.0, LoadError::ActionRange);
    check(&pend, &|s| s.actions[0].bits = 0, LoadError::Bits);
    check(
        &pend,
        &|s| s.actions[0].skew = SkewSpec::Power { exponent: -1.0 },
        LoadError::Skew,
    );
    check(&pend, &|s| s.normalise[1].1 = 0.0, LoadError::Normalisation);
    check(
        &pend,
        &|s| s.normalise[1].0 = f32::INFINITY,
        LoadError::Normalisation,
    );
    check(
        &pend,
        &|s| {
            s.normalise.pop();
        },
        LoadError::Normalisation,
    );
    check(&pend, &|s| s.state_dim = 3, LoadError::BasisShape);
    check(
        &pend,
        &|s| {
            if let BasisSpec::Rbf { sigma, .. } = &mut s.basis {
                *sigma = 0.0;
            }
        },
        LoadError::RbfGrid,
    );
    check(
        &pend,
        &|s| {
            s.weights.pop();
        },
        LoadError::WeightCount,
    );
    check(&pend, &|s| s.weights[3] = f32::NAN, LoadError::NonFinite);
    let poly = tracking_bas(&[4]);
    check(
        &poly,
        &|s| {
            if let BasisSpec::Poly { terms, .. } = &mut s.basis {
                terms[0][0] = 9;
            }
        },
        LoadError::Monomial,
    );
    let trees = tracking_trees();
    check(
        &trees,
        &|s| {
            if let BasisSpec::Trees { nodes, .. } = &mut s.basis {
                nodes[0].right = 1;
            }
        },
        LoadError::TreeIndex,
    );
    check(
        &trees,
        &|s| {
            if let BasisSpec::Trees { nodes, .. } = &mut s.basis {
                nodes[0].feature = Some(2);
            }
        },
        LoadError::TreeIndex,
    );
    check(
        &trees,
        &|s| {
            if let BasisSpec::Trees { nodes, .. } = &mut s.basis {
                nodes[1].value = f32::INFINITY;
            }
        },
        LoadError::NonFinite,
    );
    for f32_leaves in [false, true] {
        let compact = tracking_compact_trees(f32_leaves, f32_leaves);
        let tweak = |f: &dyn Fn(&mut BasisSpec)| {
            let mut s = compact.clone();
            f(&mut s.basis);
            s
        };
        type Edit = fn(&mut BasisSpec);
        let cases: [(Edit, LoadError); 12] = [
            (|b| cs(b).0[1].right = 5, LoadError::TreeIndex),
            (|b| cs(b).0[0].right = 1, LoadError::TreeIndex),
            (|b| cs(b).0[0].left_leaf = true, LoadError::TreeIndex),
            (|b| cs(b).0[2].right_leaf = false, LoadError::TreeIndex),
            (|b| cs(b).0[0].feature = 2, LoadError::TreeIndex),
            (|b| cs(b).0[0].feature = 16, LoadError::TreeIndex),
            (|b| cs(b).1[1] = 7, LoadError::TreeIndex),
            (|b| cs(b).1[0] = 1, LoadError::TreeIndex),
            (|b| cs(b).2[1].1 = 0.0, LoadError::NonFinite),
            (|b| cs(b).2[0].0 = f32::NAN, LoadError::NonFinite),
            (|b| cs(b).2[0].1 = 1.0e35, LoadError::NonFinite),
            (|b| *cs(b).3 = 3, LoadError::TreeIndex),
        ];
        for (i, (edit, want)) in cases.into_iter().enumerate() {
            let s = tweak(&edit);
            assert_eq!(s.to_blob().unwrap_err(), want, "case {i}");
        }
        // A leaf too few or too many.
        let s = tweak(&|b| match cs(b).4 {
            CompactLeavesSpec::F32 { values } => {
                values.pop();
            }
            CompactLeavesSpec::U16 { codes, .. } => codes.push(0),
        });
        assert_eq!(s.to_blob().unwrap_err(), LoadError::TreeIndex);
        let s = tweak(&|b| match cs(b).4 {
            CompactLeavesSpec::F32 { values } => values[0] = f32::INFINITY,
            CompactLeavesSpec::U16 { scale, .. } => *scale = -1.0,
        });
        assert_eq!(s.to_blob().unwrap_err(), LoadError::NonFinite);
    }
    // The reserved head bits, which the writer cannot set: flipped in the blob.
    let compact = tracking_compact_trees(false, false);
    let good = compact.to_blob().unwrap();
    let at = good
        .windows(5)
        .position(|w| w == [0x01, 0x01, 0x00, 0x02, 0x00])
        .unwrap();
    for bit in [0x10u8, 0x20] {
        let mut b = good[..good.len() - 4].to_vec();
        b[at] |= bit;
        let crc = crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(Policy::new_checked(&b).unwrap_err(), LoadError::TreeIndex);
    }
    check(
        &sign_aam(),
        &|s| {
            if let ControllerSpec::Aam { factor, .. } = &mut s.controller {
                *factor = 1.0;
            }
        },
        LoadError::Controller,
    );
    check(
        &sign_discrete(),
        &|s| {
            s.controller = ControllerSpec::Discrete {
                actions: std::vec![std::vec![2.0]],
            }
        },
        LoadError::Controller,
    );
    check(
        &tracking_exhaustive(3),
        &|s| s.controller = ControllerSpec::Exhaustive { per_dim: 1 },
        LoadError::Controller,
    );
    // 64 blocks is the most: a discrete controller with 65 actions does not fit.
    check(
        &sign_discrete(),
        &|s| {
            s.controller = ControllerSpec::Discrete {
                actions: (0..65).map(|_| std::vec![0.0]).collect(),
            };
            s.weights = std::vec![0.0; 130];
        },
        LoadError::Capacity,
    );
}
