//! Decisions per second on the host: `decide` alone (no plant), on the committed firmware
//! blobs (`firmware/blobs`, the paper's architectures with deterministic pseudo-random
//! weights; the cost of a decision does not depend on the weights' values).
//!
//! `cargo bench -p bas-runtime --bench decide --features std`
//!
//! (`std` as the trainer and the simulator build the runtime: it lets the compiler
//! vectorise the square roots of the radial functions; without it the numbers are the
//! `no_std` build's.)
//!
//! Each iteration decides 1,000 states of a fixed pseudo-random sequence inside the
//! pendulum's domain, through a `SimCounter` with an unlimited budget (what
//! `firmware-sim` does), so criterion's "elements/s" is decisions per second.

#![allow(clippy::expect_used, clippy::indexing_slicing)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};

macro_rules! blob {
    ($name:literal) => {
        (
            $name,
            include_bytes!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../firmware/blobs/",
                $name,
                ".bas"
            ))
            .as_slice(),
        )
    };
}

const BLOBS: &[(&str, &[u8])] = &[
    blob!("pendulum-bas8-exact"),
    blob!("pendulum-bas8-fast"),
    blob!("pendulum-bas16-exact"),
    blob!("pendulum-exhaustive256-exact"),
    blob!("pendulum-discrete3-exact"),
    blob!("double-integrator-poly-bas8-exact"),
    blob!("car-trees-bas8"),
];

const STATES: usize = 1000;

fn states(dim: usize) -> Vec<f32> {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    (0..STATES * dim)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("decide");
    for &(name, blob) in BLOBS {
        let policy = Policy::new_checked(blob).expect("committed blob loads");
        let dim = policy.state_dim();
        let xs = states(dim);
        let mut ctl = Controller::new(policy);
        g.throughput(Throughput::Elements(STATES as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut acc = 0f32;
                for x in xs.chunks_exact(dim) {
                    let d = ctl
                        .decide(x, UNLIMITED, &mut SimCounter::new())
                        .expect("valid state");
                    acc += d.action[0];
                }
                acc
            })
        });
    }
    g.finish();
}

criterion_group!(decide, benches);
criterion_main!(decide);
