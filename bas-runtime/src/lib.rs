#![doc = include_str!("../README.md")]
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(unsafe_code)]
#![warn(missing_docs)]
// No panic path on the target: what could panic is refused at compile time.
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::unreachable
)]
// `!(a < b)` is how this crate rejects NaN along with out-of-order values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

#[cfg(any(test, feature = "alloc"))]
extern crate alloc;

pub mod action;
pub mod basis;
pub mod blob;
pub mod controller;
mod error;
mod greedy;
mod le;
pub mod math;
pub mod search;
#[cfg(any(test, feature = "testkit"))]
pub mod testkit;
pub mod trainer_support;

pub use action::{ActionSpace, Skew, MAX_BITS};
pub use basis::{Basis, RbfKernel, MAX_INPUTS};
#[cfg(any(test, feature = "alloc"))]
pub use blob::{ActionSpec, BasisSpec, ControllerSpec, PolicySpec, SkewSpec, TreeNodeSpec};
#[cfg(any(test, feature = "alloc"))]
pub use blob::{CompactLeavesSpec, CompactSplitSpec};
pub use blob::{Policy, FORMAT_VERSION, MAGIC};
pub use budget::{
    CostModel, CostUnit, CycleCounter, QueryCosts, SimCounter, FIRST_QUERY_FACTOR, UNLIMITED,
};
/// The cycle counter and the cost model ([`controller::budget`], re-exported at its old path).
pub use controller::budget;
pub use controller::{Action, Controller, ControllerKind, Decision};

/// Bytes of a [`Controller`] on a 32-bit target such as the Cortex-M4F (checked at
/// compile time there): the RAM a firmware reserves for one.
pub const CONTROLLER_BYTES_32: usize = 1072;
#[cfg(target_pointer_width = "32")]
const _: () = assert!(core::mem::size_of::<Controller<'static>>() == CONTROLLER_BYTES_32);

/// An upper bound on the stack one `decide` takes on a Cortex-M4F (this crate at
/// `opt-level = 3`), over every kind of policy: the firmware parity test measures each
/// committed blob's peak by stack painting and fails if one exceeds it.
pub const DECIDE_STACK_BOUND_M4F: usize = 1280;
pub use error::{CalibrationError, DecideError, LoadError};
pub use math::MathKernel;
pub use search::Search;

/// Most action variables a policy may have (section 3.3's joint decisions over `2^n`):
/// the length of an [`Action`].
pub const MAX_ACTION_VARS: usize = 4;
/// Most state variables a policy may have: the longest state `decide` takes.
pub const MAX_STATE_DIM: usize = 12;
/// Most value blocks (decision choices or discrete actions) a policy may have.
pub const MAX_BLOCKS: usize = 64;
/// Longest domain name a blob may carry.
pub const MAX_DOMAIN_LEN: usize = 32;

/// A small valid pendulum-shaped BAS policy blob, for examples and tests.
#[cfg(any(test, feature = "alloc"))]
#[doc(hidden)]
pub fn example_blob() -> alloc::vec::Vec<u8> {
    use alloc::vec;
    let levels = vec![vec![-1.0, 0.0, 1.0]; 3];
    let spec = PolicySpec {
        domain: "pendulum".into(),
        state_dim: 2,
        discount: 0.95,
        kernel: MathKernel::Exact,
        actions: vec![ActionSpec {
            lo: -50.0,
            hi: 50.0,
            bits: 8,
            skew: SkewSpec::Linear,
        }],
        normalise: vec![(0.0, core::f32::consts::FRAC_PI_2), (0.0, 2.0), (0.0, 50.0)],
        basis: BasisSpec::Rbf {
            constant: true,
            kernel: RbfKernel::Distance,
            sigma: 1.0,
            levels,
        },
        controller: ControllerSpec::Bas,
        // Block 0 (decrease) and block 1 (increase): prefer pushing toward -theta.
        weights: (0..56).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.1).collect(),
    };
    spec.to_blob().unwrap_or_default()
}
