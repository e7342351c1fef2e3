//! A C ABI over [`bas_runtime`]: check a policy blob, place a controller in memory the
//! caller provides, and decide under a cycle budget read from a callback, the Cortex-M
//! DWT cycle counter, or the cost model's deterministic counter.
//!
//! The C declarations are in `include/bas.h`, generated from this file by `cbindgen`
//! (`tests/it/header.rs` fails when the committed header is stale; `BAS_BLESS=1` rewrites
//! it). How to use it from C is in the crate's `README.md`.
//!
//! Properties, as for the runtime: `no_std`, no allocator, no global or static mutable
//! state, and no panic path in any entry point on `thumbv7em-none-eabihf` (proven at
//! link time by `tools/panic-check/check.sh --capi`). Every entry point checks its
//! pointers for NULL (and the controller memory and state for size and alignment) and
//! reports a [`BasStatus`]; what it cannot check (that a non-NULL pointer points where
//! it says, that the blob outlives its controller) is the caller's contract, stated on
//! each function.
//!
//! Codes: `BAS_OK` is 0; each variant of the runtime's error types,
//! [`bas_runtime::LoadError`], [`bas_runtime::DecideError`] and
//! [`bas_runtime::CalibrationError`], has a code of its own below 100 (1 to 22 and 26 for
//! loading, 23 and 24 for deciding, 27 for a calibration; 25 was the writer's
//! `BufferTooSmall` and stays unused); the errors of this API itself start at 100. The
//! numbers are stable: a new runtime variant gets the next free number below 100.

#![no_std]
#![warn(missing_docs)]
// No panic path on the target, and every unsafe block says why it is sound.
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::unreachable,
    clippy::undocumented_unsafe_blocks
)]

// Hosted targets: a staticlib needs a panic handler and the C runtime's start-up, which
// std provides; nothing in this crate uses std otherwise (it is `no_std` on every
// target). On bare metal the crate defines its own handler below, which the link-time
// check proves unreachable.
#[cfg(not(target_os = "none"))]
extern crate std;

use core::ffi::{c_char, c_void, CStr};
use core::mem::{align_of, size_of};

use bas_runtime::{
    CalibrationError, Controller, CostModel, CostUnit, CycleCounter, DecideError, Decision,
    LoadError, Policy, QueryCosts, SimCounter,
};

/// Most action variables a policy may have (the length of every action array here).
pub const BAS_MAX_ACTIONS: usize = 4;
/// Most state variables a policy may have.
pub const BAS_MAX_STATE: usize = 12;
/// Bytes of a domain name buffer: the longest name a blob may carry (32) and a NUL.
pub const BAS_DOMAIN_BUF: usize = 33;
/// The budget meaning "as many queries as the policy needs".
pub const BAS_UNLIMITED: u32 = u32::MAX;

/// Bytes of memory a controller needs (`bas_controller_init`). Target dependent: this
/// value is for 32-bit targets (Cortex-M), checked at compile time.
#[cfg(target_pointer_width = "32")]
pub const BAS_CONTROLLER_SIZE: usize = 1072;
/// Alignment in bytes the controller memory needs.
#[cfg(target_pointer_width = "32")]
pub const BAS_CONTROLLER_ALIGN: usize = 4;
/// Bytes of memory a controller needs (`bas_controller_init`). Target dependent: this
/// value is for 64-bit targets (hosts), checked at compile time.
#[cfg(target_pointer_width = "64")]
pub const BAS_CONTROLLER_SIZE: usize = 1240;
/// Alignment in bytes the controller memory needs.
#[cfg(target_pointer_width = "64")]
pub const BAS_CONTROLLER_ALIGN: usize = 8;

#[cfg(not(any(target_pointer_width = "32", target_pointer_width = "64")))]
compile_error!("bas-capi: no BAS_CONTROLLER_SIZE for this pointer width; measure and add it");

// The header's numbers are the target's: a runtime change that moves them stops the
// build here (update the constants, then `BAS_BLESS=1 cargo test -p bas-capi`).
const _: () = assert!(
    size_of::<Controller<'static>>() == BAS_CONTROLLER_SIZE,
    "BAS_CONTROLLER_SIZE is not size_of::<Controller>() on this target"
);
const _: () = assert!(
    align_of::<Controller<'static>>() == BAS_CONTROLLER_ALIGN,
    "BAS_CONTROLLER_ALIGN is not align_of::<Controller>() on this target"
);
const _: () = assert!(size_of::<BasController>() == BAS_CONTROLLER_SIZE);
const _: () = assert!(align_of::<BasController>() == BAS_CONTROLLER_ALIGN);
const _: () = assert!(size_of::<BasControllerStorage>() == BAS_CONTROLLER_SIZE);
const _: () = assert!(align_of::<BasControllerStorage>() >= BAS_CONTROLLER_ALIGN);
#[cfg(target_pointer_width = "32")]
const _: () = assert!(BAS_CONTROLLER_SIZE == bas_runtime::CONTROLLER_BYTES_32);
const _: () = assert!(BAS_MAX_ACTIONS == bas_runtime::MAX_ACTION_VARS);
const _: () = assert!(BAS_MAX_STATE == bas_runtime::MAX_STATE_DIM);
const _: () = assert!(BAS_DOMAIN_BUF == bas_runtime::MAX_DOMAIN_LEN + 1);

/// A status code: `BAS_OK` (0) or what went wrong. Returned by every fallible entry
/// point; `bas_strerror` gives its text.
#[repr(i32)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[allow(non_camel_case_types)]
pub enum BasStatus {
    /// Success.
    BAS_OK = 0,
    /// The bytes do not start with the blob magic `BASP`.
    BAS_ERR_BAD_MAGIC = 1,
    /// The blob was written by a format version this runtime does not read.
    BAS_ERR_UNSUPPORTED_VERSION = 2,
    /// The blob is shorter than its own fields say it is.
    BAS_ERR_TRUNCATED = 3,
    /// The CRC-32 at the end of the blob does not match its contents.
    BAS_ERR_CHECKSUM = 4,
    /// The blob's fields do not decode.
    BAS_ERR_MALFORMED = 5,
    /// There are bytes between the last field and the checksum.
    BAS_ERR_TRAILING_BYTES = 6,
    /// The domain name is empty or longer than 32 bytes.
    BAS_ERR_DOMAIN_NAME = 7,
    /// The state dimension is zero or above `BAS_MAX_STATE`.
    BAS_ERR_STATE_DIM = 8,
    /// The discount factor is not a number in `[0, 1]`.
    BAS_ERR_DISCOUNT = 9,
    /// There are no action variables, or more than `BAS_MAX_ACTIONS`.
    BAS_ERR_ACTION_COUNT = 10,
    /// An action range is not finite with `lo < hi`.
    BAS_ERR_ACTION_RANGE = 11,
    /// A resolution is outside `1..=24` bits.
    BAS_ERR_BITS = 12,
    /// A skew is not monotone, not finite, or its table does not span the range.
    BAS_ERR_SKEW = 13,
    /// A basis input's normalisation is not finite or has a zero scale.
    BAS_ERR_NORMALISATION = 14,
    /// The basis does not match the inputs its controller feeds it.
    BAS_ERR_BASIS_SHAPE = 15,
    /// The RBF grid is empty, too large, or its width is not positive and finite.
    BAS_ERR_RBF_GRID = 16,
    /// A polynomial basis has no terms, too many, or an exponent table of the wrong size.
    BAS_ERR_MONOMIAL = 17,
    /// A tree's node array is malformed.
    BAS_ERR_TREE_INDEX = 18,
    /// The controller's parameters are invalid.
    BAS_ERR_CONTROLLER = 19,
    /// The number of weights is not what the basis and controller require.
    BAS_ERR_WEIGHT_COUNT = 20,
    /// A weight, threshold, centre or other stored number is NaN or infinite.
    BAS_ERR_NON_FINITE = 21,
    /// The policy needs more working space than the runtime has.
    BAS_ERR_CAPACITY = 22,
    /// A state passed to a decide function has the wrong number of components.
    BAS_ERR_STATE_LENGTH = 23,
    /// A state passed to a decide function contains NaN or an infinity.
    BAS_ERR_NON_FINITE_STATE = 24,
    /// The blob is well formed but needs a controller, basis or skew that this build of
    /// the runtime left out (its Cargo feature is off). (Code 25 is retired.)
    BAS_ERR_UNSUPPORTED = 26,
    /// A calibration given to `bas_calibration_set` or `bas_controller_init_with` cannot
    /// be a controller's measurements (`min` above `max`, or one of them 0).
    BAS_ERR_INCONSISTENT = 27,
    /// A pointer argument that must not be NULL is NULL.
    BAS_ERR_NULL_POINTER = 100,
    /// The memory given to `bas_controller_init` is smaller than `BAS_CONTROLLER_SIZE`.
    BAS_ERR_MEMORY_TOO_SMALL = 101,
    /// The memory given to `bas_controller_init` is not aligned to
    /// `BAS_CONTROLLER_ALIGN`, or a state pointer is not aligned for `float`.
    BAS_ERR_MISALIGNED = 102,
    /// A runtime error this version of the C API has no code for (a newer runtime).
    BAS_ERR_RUNTIME_OTHER = 127,
}

use BasStatus::*;

/// Every load error with its code, in the runtime's declaration order (the tests check
/// this table against `load_status` and against the runtime's source).
#[doc(hidden)]
pub const LOAD_ERRORS: [(LoadError, BasStatus); 23] = [
    (LoadError::BadMagic, BAS_ERR_BAD_MAGIC),
    (LoadError::UnsupportedVersion, BAS_ERR_UNSUPPORTED_VERSION),
    (LoadError::Truncated, BAS_ERR_TRUNCATED),
    (LoadError::Checksum, BAS_ERR_CHECKSUM),
    (LoadError::Malformed, BAS_ERR_MALFORMED),
    (LoadError::TrailingBytes, BAS_ERR_TRAILING_BYTES),
    (LoadError::DomainName, BAS_ERR_DOMAIN_NAME),
    (LoadError::StateDim, BAS_ERR_STATE_DIM),
    (LoadError::Discount, BAS_ERR_DISCOUNT),
    (LoadError::ActionCount, BAS_ERR_ACTION_COUNT),
    (LoadError::ActionRange, BAS_ERR_ACTION_RANGE),
    (LoadError::Bits, BAS_ERR_BITS),
    (LoadError::Skew, BAS_ERR_SKEW),
    (LoadError::Normalisation, BAS_ERR_NORMALISATION),
    (LoadError::BasisShape, BAS_ERR_BASIS_SHAPE),
    (LoadError::RbfGrid, BAS_ERR_RBF_GRID),
    (LoadError::Monomial, BAS_ERR_MONOMIAL),
    (LoadError::TreeIndex, BAS_ERR_TREE_INDEX),
    (LoadError::Controller, BAS_ERR_CONTROLLER),
    (LoadError::WeightCount, BAS_ERR_WEIGHT_COUNT),
    (LoadError::NonFinite, BAS_ERR_NON_FINITE),
    (LoadError::Capacity, BAS_ERR_CAPACITY),
    (LoadError::Unsupported, BAS_ERR_UNSUPPORTED),
];

/// Every decide error with its code, in the runtime's declaration order.
#[doc(hidden)]
pub const DECIDE_ERRORS: [(DecideError, BasStatus); 2] = [
    (DecideError::StateLength, BAS_ERR_STATE_LENGTH),
    (DecideError::NonFiniteState, BAS_ERR_NON_FINITE_STATE),
];

/// Every calibration error with its code, in the runtime's declaration order.
#[doc(hidden)]
pub const CALIBRATION_ERRORS: [(CalibrationError, BasStatus); 1] =
    [(CalibrationError::Inconsistent, BAS_ERR_INCONSISTENT)];

/// The code of a calibration error.
#[doc(hidden)]
pub fn calibration_status(e: CalibrationError) -> BasStatus {
    match e {
        CalibrationError::Inconsistent => BAS_ERR_INCONSISTENT,
        // `CalibrationError` is non-exhaustive; tests/it/errors.rs fails when a variant lands here.
        _ => BAS_ERR_RUNTIME_OTHER,
    }
}

/// The code of a load error.
#[doc(hidden)]
pub fn load_status(e: LoadError) -> BasStatus {
    match e {
        LoadError::BadMagic => BAS_ERR_BAD_MAGIC,
        LoadError::UnsupportedVersion => BAS_ERR_UNSUPPORTED_VERSION,
        LoadError::Truncated => BAS_ERR_TRUNCATED,
        LoadError::Checksum => BAS_ERR_CHECKSUM,
        LoadError::Malformed => BAS_ERR_MALFORMED,
        LoadError::TrailingBytes => BAS_ERR_TRAILING_BYTES,
        LoadError::DomainName => BAS_ERR_DOMAIN_NAME,
        LoadError::StateDim => BAS_ERR_STATE_DIM,
        LoadError::Discount => BAS_ERR_DISCOUNT,
        LoadError::ActionCount => BAS_ERR_ACTION_COUNT,
        LoadError::ActionRange => BAS_ERR_ACTION_RANGE,
        LoadError::Bits => BAS_ERR_BITS,
        LoadError::Skew => BAS_ERR_SKEW,
        LoadError::Normalisation => BAS_ERR_NORMALISATION,
        LoadError::BasisShape => BAS_ERR_BASIS_SHAPE,
        LoadError::RbfGrid => BAS_ERR_RBF_GRID,
        LoadError::Monomial => BAS_ERR_MONOMIAL,
        LoadError::TreeIndex => BAS_ERR_TREE_INDEX,
        LoadError::Controller => BAS_ERR_CONTROLLER,
        LoadError::WeightCount => BAS_ERR_WEIGHT_COUNT,
        LoadError::NonFinite => BAS_ERR_NON_FINITE,
        LoadError::Capacity => BAS_ERR_CAPACITY,
        LoadError::Unsupported => BAS_ERR_UNSUPPORTED,
        // `LoadError` is non-exhaustive; tests/it/errors.rs fails when a variant lands here.
        _ => BAS_ERR_RUNTIME_OTHER,
    }
}

/// The code of a decide error.
#[doc(hidden)]
pub fn decide_status(e: DecideError) -> BasStatus {
    match e {
        DecideError::StateLength => BAS_ERR_STATE_LENGTH,
        DecideError::NonFiniteState => BAS_ERR_NON_FINITE_STATE,
        // `DecideError` is non-exhaustive; tests/it/errors.rs fails when a variant lands here.
        _ => BAS_ERR_RUNTIME_OTHER,
    }
}

/// The text of a code (the runtime's `Display` text for its errors).
fn message(code: i32) -> &'static CStr {
    match code {
        0 => c"ok",
        1 => c"not a BAS policy blob (bad magic)",
        2 => c"policy blob format version not supported by this runtime",
        3 => c"policy blob is truncated",
        4 => c"policy blob checksum mismatch (corrupted bytes)",
        5 => c"policy blob fields do not decode",
        6 => c"policy blob has unexpected bytes before its checksum",
        7 => c"policy blob domain name is empty or too long",
        8 => c"policy state dimension is zero or too large",
        9 => c"policy discount factor is not in [0, 1]",
        10 => c"policy must have between 1 and 4 action variables",
        11 => c"action range must be finite with lo < hi",
        12 => c"action resolution must be between 1 and 24 bits",
        13 => c"action skew is not a finite monotone map onto the range",
        14 => c"basis normalisation is not finite or has a zero scale",
        15 => c"basis inputs do not match the controller",
        16 => c"RBF grid is empty or too large, or sigma is not positive",
        17 => c"polynomial basis terms are missing or malformed",
        18 => c"tree ensemble has a node index or feature out of range",
        19 => c"controller parameters are invalid",
        20 => c"number of weights does not match basis and controller",
        21 => c"policy contains a NaN or infinite number",
        22 => c"policy exceeds the runtime's fixed capacity",
        23 => c"state has the wrong number of components",
        24 => c"state contains NaN or an infinite value",
        26 => c"policy needs a controller, basis or skew this runtime was built without",
        27 => c"calibration query costs are inconsistent (min above max, or one of them 0)",
        100 => c"a required pointer argument is NULL",
        101 => c"controller memory is smaller than BAS_CONTROLLER_SIZE",
        102 => c"memory or state is not aligned (BAS_CONTROLLER_ALIGN, float)",
        127 => c"runtime error unknown to this version of the C API",
        _ => c"unknown BAS status code",
    }
}

/// Memory for one controller with the right size and alignment, for callers that want
/// a typed object: `static bas_controller_storage mem;` then
/// `bas_controller_init(&mem, sizeof mem, ...)`. Any other memory of at least
/// `BAS_CONTROLLER_SIZE` bytes aligned to `BAS_CONTROLLER_ALIGN` serves as well.
#[repr(C)]
pub union BasControllerStorage {
    /// The bytes (opaque: written only by `bas_controller_init`).
    pub bytes: [u8; BAS_CONTROLLER_SIZE],
    /// Gives the union the controller's alignment.
    pub align: usize,
}

/// A controller: a checked policy (borrowing its blob) and the scratch memory its
/// decisions use. Opaque to C; it lives in memory the caller provides to
/// `bas_controller_init`, and is used only through a `bas_controller *`.
pub struct BasController {
    inner: Controller<'static>,
}

/// What a policy blob says about itself (`bas_policy_check`, `bas_controller_info`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasPolicyInfo {
    /// The plant's name, NUL-terminated (`"pendulum"`, ...).
    pub domain: [c_char; BAS_DOMAIN_BUF],
    /// Components of the state a decide function takes.
    pub state_dim: u32,
    /// Action variables (1 to `BAS_MAX_ACTIONS`); entries past it in the arrays are 0.
    pub n_actions: u32,
    /// Lower end of each action variable's range.
    pub lo: [f32; BAS_MAX_ACTIONS],
    /// Upper end of each action variable's range.
    pub hi: [f32; BAS_MAX_ACTIONS],
    /// Resolution of each action variable, in bits.
    pub bits: [u8; BAS_MAX_ACTIONS],
    /// The action to apply when no decision can be had (the centre of every range): what
    /// a decide function also writes on error.
    pub safe_action: [f32; BAS_MAX_ACTIONS],
}

/// The result of one decision.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BasDecision {
    /// The action, one value per action variable, each inside its range; entries from
    /// `n_actions` on are 0.
    pub action: [f32; BAS_MAX_ACTIONS],
    /// Policy queries made (feature evaluations).
    pub queries: u32,
    /// Number of action variables (valid entries of `action`).
    pub n_actions: u8,
    /// Resolution reached, in bits per action variable: the binary decisions BAS made;
    /// 1 for an AAM step; `ceil(log2(candidates))` for a complete discrete or exhaustive
    /// scan; 0 when nothing was decided (a zero budget, or an error).
    pub bits: u8,
    /// Whether the budget stopped the decision before it was complete.
    pub truncated: bool,
    /// Whether the decision ended late: the budget was below the modelled fixed part, or
    /// the counter measured more cycles than the budget from the call's first reading
    /// to its last. Never set with `BAS_UNLIMITED`. Count these: each is a deadline the
    /// budget did not keep (see "Budgets" above).
    pub late: bool,
}

/// The cost model a controller bounds its budget with, in cycles of the counter its
/// decisions read: every coefficient of the runtime's `CostModel` (its documentation
/// says what each counts). `bas_cost_model_cortex_m4f` gives the fitted Cortex-M4F model
/// at a board's measured cycles per instruction; `bas_controller_cost_model` a
/// controller's current one.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BasCostModel {
    /// Fixed cost of one decide call.
    pub decide: u32,
    /// Normalising one input.
    pub per_input: u32,
    /// Fixed cost of one query.
    pub query: u32,
    /// One input's share of one RBF centre's distance.
    pub per_centre_input: u32,
    /// One `exp` with the exact kernel.
    pub exp_exact: u32,
    /// One `exp` with the fast kernel.
    pub exp_fast: u32,
    /// One `sqrt` with the exact kernel.
    pub sqrt_exact: u32,
    /// One `sqrt` with the fast kernel.
    pub sqrt_fast: u32,
    /// One multiplication in a polynomial term, or one term's overhead.
    pub per_term_factor: u32,
    /// One feature-times-weight multiply-add.
    pub per_weight: u32,
    /// One tree node visited.
    pub per_tree_node: u32,
    /// Comparing one block's value in the argmax.
    pub per_block: u32,
    /// Mapping one action variable's search point to its value.
    pub per_action: u32,
    /// Declared variation of one query's cycles, percent either side of a steady cost
    /// (0 to 90; more counts as 90): the bound on a query is then at least the fastest
    /// measured times (100 + j) / (100 - j).
    pub jitter_pct: u8,
}

impl BasCostModel {
    fn of(m: &CostModel) -> Self {
        BasCostModel {
            decide: m.decide,
            per_input: m.per_input,
            query: m.query,
            per_centre_input: m.per_centre_input,
            exp_exact: m.exp_exact,
            exp_fast: m.exp_fast,
            sqrt_exact: m.sqrt_exact,
            sqrt_fast: m.sqrt_fast,
            per_term_factor: m.per_term_factor,
            per_weight: m.per_weight,
            per_tree_node: m.per_tree_node,
            per_block: m.per_block,
            per_action: m.per_action,
            jitter_pct: m.jitter_pct,
        }
    }

    fn model(&self) -> CostModel {
        CostModel {
            unit: CostUnit::Cycles,
            decide: self.decide,
            per_input: self.per_input,
            query: self.query,
            per_centre_input: self.per_centre_input,
            exp_exact: self.exp_exact,
            exp_fast: self.exp_fast,
            sqrt_exact: self.sqrt_exact,
            sqrt_fast: self.sqrt_fast,
            per_term_factor: self.per_term_factor,
            per_weight: self.per_weight,
            per_tree_node: self.per_tree_node,
            per_block: self.per_block,
            per_action: self.per_action,
            jitter_pct: self.jitter_pct,
        }
    }
}

/// A controller's calibration: the query costs it has measured on its counter, to save
/// (`bas_calibration_get`) and give to a later controller of the same policy on the same
/// core (`bas_calibration_set`, `bas_controller_init_with`), which then starts with the
/// learned bound instead of `BAS_FIRST_QUERY_FACTOR` times the model. All 0: nothing
/// measured.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BasCalibration {
    /// The slowest query measured, in counter cycles; 0 before the first.
    pub max: u32,
    /// The fastest query measured; 0 before the first.
    pub min: u32,
    /// The model's query cost scaled by the slowest measured / modelled fixed part; 0
    /// before the first.
    pub scaled: u32,
}

impl BasCalibration {
    fn costs(&self) -> QueryCosts {
        QueryCosts {
            max: self.max,
            min: self.min,
            scaled: self.scaled,
        }
    }
}

/// Before a controller has measured a query (no calibration), it starts one only if the
/// model's query cost times this factor fits the budget.
pub const BAS_FIRST_QUERY_FACTOR: u32 = 2;
const _: () = assert!(BAS_FIRST_QUERY_FACTOR == bas_runtime::FIRST_QUERY_FACTOR);

/// A free-running cycle counter: returns the current count (it may wrap; only
/// differences are used). `user` is the pointer given to `bas_decide`. Called at the
/// start of a decision and before and after each query; it must not use the controller
/// being decided with.
pub type BasNowFn = Option<unsafe extern "C" fn(user: *mut c_void) -> u32>;

/// The cycle counter a decision reads: one type, so that `decide` is compiled once.
enum Clock {
    /// The caller's callback.
    Callback {
        now: unsafe extern "C" fn(*mut c_void) -> u32,
        user: *mut c_void,
    },
    /// The cost model's deterministic counter.
    Model(SimCounter),
    /// The DWT cycle counter of a Cortex-M.
    #[cfg(all(target_arch = "arm", target_os = "none"))]
    Dwt,
}

#[cfg(all(target_arch = "arm", target_os = "none"))]
const DWT_CYCCNT: usize = 0xE000_1004;

impl CycleCounter for Clock {
    #[inline]
    fn now(&mut self) -> u32 {
        match self {
            // SAFETY: `bas_decide`'s contract: `now` may be called with `user`.
            Clock::Callback { now, user } => unsafe { now(*user) },
            Clock::Model(c) => c.now(),
            #[cfg(all(target_arch = "arm", target_os = "none"))]
            // SAFETY: DWT_CYCCNT is a read-only-to-us memory-mapped register present on
            // every ARMv7-M and ARMv8-M core (`bas_decide_dwt`'s contract).
            Clock::Dwt => unsafe { core::ptr::read_volatile(DWT_CYCCNT as *const u32) },
        }
    }

    #[inline]
    fn charge(&mut self, cycles: u32) {
        if let Clock::Model(c) = self {
            c.charge(cycles);
        }
    }

    #[inline]
    fn is_model(&self) -> bool {
        matches!(self, Clock::Model(_))
    }
}

fn fill_info(p: &Policy<'_>, info: &mut BasPolicyInfo) {
    *info = BasPolicyInfo {
        domain: [0; BAS_DOMAIN_BUF],
        state_dim: p.state_dim() as u32,
        n_actions: p.actions().len() as u32,
        lo: [0.0; BAS_MAX_ACTIONS],
        hi: [0.0; BAS_MAX_ACTIONS],
        bits: [0; BAS_MAX_ACTIONS],
        safe_action: [0.0; BAS_MAX_ACTIONS],
    };
    // The last byte stays 0: a loaded domain name has at most 32 bytes.
    for (d, &b) in info.domain.iter_mut().zip(p.domain().as_bytes()) {
        *d = b as c_char;
    }
    for (i, a) in p.actions().iter().enumerate() {
        if let Some(x) = info.lo.get_mut(i) {
            *x = a.lo();
        }
        if let Some(x) = info.hi.get_mut(i) {
            *x = a.hi();
        }
        if let Some(x) = info.bits.get_mut(i) {
            *x = a.bits();
        }
    }
    for (d, &s) in info.safe_action.iter_mut().zip(p.safe_action().iter()) {
        *d = s;
    }
}

/// # Safety
/// `blob` is NULL or valid for reads of `len` bytes for `'a`, unchanged meanwhile.
unsafe fn blob_slice<'a>(blob: *const u8, len: usize) -> Result<&'a [u8], BasStatus> {
    if blob.is_null() {
        return Err(BAS_ERR_NULL_POINTER);
    }
    // SAFETY: non-NULL, and the caller's contract gives `len` readable, unchanging bytes
    // (a `u8` pointer is always aligned).
    Ok(unsafe { core::slice::from_raw_parts(blob, len) })
}

/// Checks a policy blob without keeping anything: returns `BAS_OK` if
/// `bas_controller_init` would accept it, else the reason. When `info` is not NULL and
/// the blob is sound, writes what the policy says about itself there (left untouched on
/// error).
///
/// # Safety
/// `blob` is NULL or points to `len` readable bytes; `info` is NULL or points to a
/// writable `bas_policy_info`. Nothing is kept after the call returns.
#[no_mangle]
pub unsafe extern "C" fn bas_policy_check(
    blob: *const u8,
    len: usize,
    info: *mut BasPolicyInfo,
) -> BasStatus {
    // SAFETY: the caller's contract on `blob`; the slice is dropped before returning.
    let bytes = match unsafe { blob_slice(blob, len) } {
        Ok(b) => b,
        Err(s) => return s,
    };
    match Policy::new_checked(bytes) {
        Ok(p) => {
            // SAFETY: NULL or a writable `bas_policy_info` (the caller's contract).
            if let Some(info) = unsafe { info.as_mut() } {
                fill_info(&p, info);
            }
            BAS_OK
        }
        Err(e) => load_status(e),
    }
}

/// Checks `blob` and places a controller for it in `mem`, which must hold at least
/// `BAS_CONTROLLER_SIZE` bytes aligned to `BAS_CONTROLLER_ALIGN` (a
/// `bas_controller_storage` does). On success `*out` is the controller (at `mem`) and
/// the result is `BAS_OK`; on failure `*out` is NULL (when `out` is not NULL) and `mem`
/// is not written.
///
/// Lifetimes: the controller borrows the blob, it does not copy it. The `len` bytes at
/// `blob` must stay valid and unchanged for as long as the controller is used (a blob in
/// flash or a `static const` array always is). The controller needs no clean-up: stop
/// using it and the memory may be reused (or passed to `bas_controller_init` again). Do
/// not copy or move the controller's bytes; use it only through the returned pointer.
///
/// # Safety
/// `mem` is NULL or valid for writes of `mem_size` bytes; `blob` is NULL or valid for
/// reads of `len` bytes, unchanged while the controller lives; `out` is NULL or a
/// writable `bas_controller *`. No other live controller may occupy `mem`.
#[no_mangle]
pub unsafe extern "C" fn bas_controller_init(
    mem: *mut c_void,
    mem_size: usize,
    blob: *const u8,
    len: usize,
    out: *mut *mut BasController,
) -> BasStatus {
    // SAFETY: this function's contract is `init`'s, without a model or calibration.
    unsafe {
        init(
            mem,
            mem_size,
            blob,
            len,
            core::ptr::null(),
            core::ptr::null(),
            out,
        )
    }
}

/// The one placement path of `bas_controller_init` and `bas_controller_init_with`.
///
/// # Safety
/// The contract of `bas_controller_init_with`.
unsafe fn init(
    mem: *mut c_void,
    mem_size: usize,
    blob: *const u8,
    len: usize,
    model: *const BasCostModel,
    calibration: *const BasCalibration,
    out: *mut *mut BasController,
) -> BasStatus {
    // SAFETY: NULL or a writable pointer slot (the caller's contract).
    let Some(out) = (unsafe { out.as_mut() }) else {
        return BAS_ERR_NULL_POINTER;
    };
    *out = core::ptr::null_mut();
    if mem.is_null() {
        return BAS_ERR_NULL_POINTER;
    }
    if mem_size < BAS_CONTROLLER_SIZE {
        return BAS_ERR_MEMORY_TOO_SMALL;
    }
    let mem = mem.cast::<BasController>();
    if !mem.is_aligned() {
        return BAS_ERR_MISALIGNED;
    }
    // SAFETY: the caller's contract: the bytes outlive the controller, unchanged, which
    // is what the `'static` borrow stands for.
    let bytes: &'static [u8] = match unsafe { blob_slice(blob, len) } {
        Ok(b) => b,
        Err(s) => return s,
    };
    let mut ctl = match Policy::new_checked(bytes) {
        Ok(p) => Controller::new(p),
        Err(e) => return load_status(e),
    };
    // SAFETY: NULL or readable values (the caller's contract).
    if let Some(m) = unsafe { model.as_ref() } {
        ctl.set_cost_model(m.model());
    }
    // SAFETY: as above.
    if let Some(c) = unsafe { calibration.as_ref() } {
        if let Err(e) = ctl.set_query_costs(c.costs()) {
            return calibration_status(e);
        }
    }
    // SAFETY: `mem` is non-NULL, aligned for `BasController`, valid for writes of at
    // least its size (checked above and by the caller's contract), and holds no live
    // controller; `BasController` has no drop glue to skip.
    unsafe { mem.write(BasController { inner: ctl }) };
    *out = mem;
    BAS_OK
}

/// As `bas_controller_init`, with the controller's cost model (`model`; NULL: the
/// default, the fitted Cortex-M4F model at 2 cycles per instruction) and a saved
/// calibration (`calibration`, from `bas_calibration_get` on a controller of the same
/// policy and core; NULL: none, the first query then needs `BAS_FIRST_QUERY_FACTOR`
/// times the model). `BAS_ERR_INCONSISTENT` if the calibration cannot be measurements;
/// on every error `*out` is NULL and `mem` is not written.
///
/// # Safety
/// As `bas_controller_init`; `model` and `calibration` are NULL or point to readable
/// values.
#[no_mangle]
pub unsafe extern "C" fn bas_controller_init_with(
    mem: *mut c_void,
    mem_size: usize,
    blob: *const u8,
    len: usize,
    model: *const BasCostModel,
    calibration: *const BasCalibration,
    out: *mut *mut BasController,
) -> BasStatus {
    // SAFETY: this function's contract is `init`'s.
    unsafe { init(mem, mem_size, blob, len, model, calibration, out) }
}

/// The controller's cost model, in the cycles it budgets (`BAS_OK`, or
/// `BAS_ERR_NULL_POINTER`).
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere; `out`
/// is NULL or points to a writable `bas_cost_model`.
#[no_mangle]
pub unsafe extern "C" fn bas_controller_cost_model(
    ctl: *const BasController,
    out: *mut BasCostModel,
) -> BasStatus {
    // SAFETY: NULL or valid pointers (the caller's contract).
    match unsafe { (ctl.as_ref(), out.as_mut()) } {
        (Some(c), Some(o)) => {
            *o = BasCostModel::of(c.inner.cost_model());
            BAS_OK
        }
        _ => BAS_ERR_NULL_POINTER,
    }
}

/// Makes `model` the controller's cost model from its next decision on (a model
/// calibrated on the board). The measured calibration stays, but for its `scaled`
/// part, which belonged to the old model. `BAS_OK`, or `BAS_ERR_NULL_POINTER`.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere;
/// `model` is NULL or points to a readable `bas_cost_model`.
#[no_mangle]
pub unsafe extern "C" fn bas_controller_set_cost_model(
    ctl: *mut BasController,
    model: *const BasCostModel,
) -> BasStatus {
    // SAFETY: NULL or valid pointers (the caller's contract).
    match unsafe { (ctl.as_mut(), model.as_ref()) } {
        (Some(c), Some(m)) => {
            c.inner.set_cost_model(m.model());
            BAS_OK
        }
        _ => BAS_ERR_NULL_POINTER,
    }
}

/// The fitted Cortex-M4F model (QEMU instruction counts) in cycles at
/// `cycles_per_instruction_milli / 1000` cycles per instruction (rounded up), declaring
/// `jitter_pct`, written to `*out`. The default model is this at 2000 and 0.
/// `BAS_OK`, or `BAS_ERR_NULL_POINTER`.
///
/// # Safety
/// `out` is NULL or points to a writable `bas_cost_model`.
#[no_mangle]
pub unsafe extern "C" fn bas_cost_model_cortex_m4f(
    cycles_per_instruction_milli: u32,
    jitter_pct: u8,
    out: *mut BasCostModel,
) -> BasStatus {
    // SAFETY: NULL or a writable value (the caller's contract).
    let Some(out) = (unsafe { out.as_mut() }) else {
        return BAS_ERR_NULL_POINTER;
    };
    let m = CostModel::CORTEX_M4F_INSTRUCTIONS
        .scaled_ratio(cycles_per_instruction_milli, 1000)
        .with_jitter(jitter_pct);
    *out = BasCostModel::of(&m);
    BAS_OK
}

/// Writes the controller's calibration (what it has measured of its queries) to
/// `*out`. `BAS_OK`, or `BAS_ERR_NULL_POINTER`.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere; `out`
/// is NULL or points to a writable `bas_calibration`.
#[no_mangle]
pub unsafe extern "C" fn bas_calibration_get(
    ctl: *const BasController,
    out: *mut BasCalibration,
) -> BasStatus {
    // SAFETY: NULL or valid pointers (the caller's contract).
    match unsafe { (ctl.as_ref(), out.as_mut()) } {
        (Some(c), Some(o)) => {
            let q = c.inner.query_costs();
            *o = BasCalibration {
                max: q.max,
                min: q.min,
                scaled: q.scaled,
            };
            BAS_OK
        }
        _ => BAS_ERR_NULL_POINTER,
    }
}

/// Restores a calibration saved by `bas_calibration_get` (all zeros forgets what was
/// measured). `BAS_OK`; `BAS_ERR_INCONSISTENT` when it cannot be measurements (the
/// controller then keeps its own); `BAS_ERR_NULL_POINTER`.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere; `cal`
/// is NULL or points to a readable `bas_calibration`.
#[no_mangle]
pub unsafe extern "C" fn bas_calibration_set(
    ctl: *mut BasController,
    cal: *const BasCalibration,
) -> BasStatus {
    // SAFETY: NULL or valid pointers (the caller's contract).
    match unsafe { (ctl.as_mut(), cal.as_ref()) } {
        (Some(c), Some(k)) => match c.inner.set_query_costs(k.costs()) {
            Ok(()) => BAS_OK,
            Err(e) => calibration_status(e),
        },
        _ => BAS_ERR_NULL_POINTER,
    }
}

/// Writes what the controller's policy says about itself to `info`. `BAS_OK`, or
/// `BAS_ERR_NULL_POINTER` when either pointer is NULL.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere;
/// `info` is NULL or points to a writable `bas_policy_info`.
#[no_mangle]
pub unsafe extern "C" fn bas_controller_info(
    ctl: *const BasController,
    info: *mut BasPolicyInfo,
) -> BasStatus {
    // SAFETY: NULL or valid pointers (the caller's contract).
    match unsafe { (ctl.as_ref(), info.as_mut()) } {
        (Some(c), Some(i)) => {
            fill_info(c.inner.policy(), i);
            BAS_OK
        }
        _ => BAS_ERR_NULL_POINTER,
    }
}

/// The budget, in the cost model's cycles, that affords exactly `queries` queries (what
/// `bas_decide_modelled` counts; multiply by the board's cycles per modelled cycle for
/// a hardware counter). 0 when `ctl` is NULL.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere.
#[no_mangle]
pub unsafe extern "C" fn bas_budget_for(ctl: *const BasController, queries: u32) -> u32 {
    // SAFETY: NULL or a valid controller (the caller's contract).
    match unsafe { ctl.as_ref() } {
        Some(c) => c.inner.budget_for(queries),
        None => 0,
    }
}

/// Forgets the state kept between decisions (AAM's previous action and step), as at the
/// start of an episode. Does nothing for the other controllers, or when `ctl` is NULL.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` not in use elsewhere.
#[no_mangle]
pub unsafe extern "C" fn bas_reset(ctl: *mut BasController) {
    // SAFETY: NULL or a valid controller used by no one else (the caller's contract).
    if let Some(c) = unsafe { ctl.as_mut() } {
        c.inner.reset();
    }
}

/// The one decision path every decide function goes through (so `decide` is compiled
/// once): checks the arguments, decides, and writes `out` (the safe action on error).
///
/// # Safety
/// The contract of `bas_decide`.
#[inline(never)]
unsafe fn decide_with(
    ctl: *mut BasController,
    state: *const f32,
    state_len: usize,
    budget: u32,
    clock: &mut Clock,
    out: *mut BasDecision,
) -> BasStatus {
    // SAFETY: NULL or valid pointers, the controller used by no one else meanwhile (the
    // caller's contract).
    let (Some(c), Some(out)) = (unsafe { ctl.as_mut() }, unsafe { out.as_mut() }) else {
        return BAS_ERR_NULL_POINTER;
    };
    let ctl = &mut c.inner;
    let refused = if state_len != ctl.policy().state_dim() {
        // Checked before the slice is formed, so a wrong length never reads past it.
        BAS_ERR_STATE_LENGTH
    } else if state.is_null() {
        BAS_ERR_NULL_POINTER
    } else if !state.is_aligned() {
        BAS_ERR_MISALIGNED
    } else {
        // SAFETY: non-NULL, aligned, and the caller's contract gives `state_len`
        // readable floats for the call.
        let s = unsafe { core::slice::from_raw_parts(state, state_len) };
        // Matched in place: the decision is read where `decide` wrote it, not moved.
        match ctl.decide(s, budget, clock) {
            Ok(d) => {
                write_decision(&d, out);
                return BAS_OK;
            }
            Err(e) => decide_status(e),
        }
    };
    *out = safe_decision(ctl.policy());
    refused
}

/// The safe action as a decision of 0 bits and no queries: what an error leaves in `out`.
#[inline(never)]
fn safe_decision(p: &Policy<'_>) -> BasDecision {
    let mut action = [0.0; BAS_MAX_ACTIONS];
    let safe = p.safe_action();
    for (d, &s) in action.iter_mut().zip(safe.iter()) {
        *d = s;
    }
    BasDecision {
        action,
        queries: 0,
        n_actions: safe.len() as u8,
        bits: 0,
        truncated: false,
        late: false,
    }
}

#[inline]
fn write_decision(d: &Decision, out: &mut BasDecision) {
    let mut action = [0.0; BAS_MAX_ACTIONS];
    // Element by element over the fixed length: a copy of `len` values would be a
    // variable-length memcpy call, about 110 instructions per decision on the M4F.
    for (i, a) in action.iter_mut().enumerate() {
        *a = d.action.get(i).copied().unwrap_or(0.0);
    }
    *out = BasDecision {
        action,
        queries: d.queries,
        n_actions: d.action.len() as u8,
        bits: d.bits,
        truncated: d.truncated,
        late: d.late,
    };
}

/// Decides the action for `state` (`state_len` floats) within `budget` cycles read from
/// `now(user)`, and writes it to `*out`.
///
/// Never starts a query that the cost bound says would overrun the budget: with too small
/// a budget it returns the best action so far (BAS: a valid, coarser action,
/// `truncated` set), and a zero budget gives the safe action. `BAS_OK`, or:
/// `BAS_ERR_STATE_LENGTH` (`state_len` is not the policy's state dimension),
/// `BAS_ERR_NON_FINITE_STATE` (NaN or infinity in the state), `BAS_ERR_NULL_POINTER`
/// (`ctl`, `out`, `now` or `state` NULL), `BAS_ERR_MISALIGNED` (`state` not aligned
/// for `float`). On every error but a NULL `ctl` or `out`, `*out` holds the policy's
/// safe action with `bits` 0, so the caller can always actuate `out->action`.
///
/// # Safety
/// `ctl` is NULL or a controller from `bas_controller_init` whose blob is still valid,
/// used by no other call while this one runs; `state` is NULL or points to `state_len`
/// readable floats; `out` is NULL or points to a writable `bas_decision`; `now` is NULL
/// or a function that may be called with `user` and does not touch `ctl`.
#[no_mangle]
pub unsafe extern "C" fn bas_decide(
    ctl: *mut BasController,
    state: *const f32,
    state_len: usize,
    budget: u32,
    now: BasNowFn,
    user: *mut c_void,
    out: *mut BasDecision,
) -> BasStatus {
    let Some(now) = now else {
        // SAFETY: the caller's contract on `ctl`; only read, for the safe action.
        if let (Some(c), Some(o)) = (unsafe { ctl.as_ref() }, unsafe { out.as_mut() }) {
            *o = safe_decision(c.inner.policy());
        }
        return BAS_ERR_NULL_POINTER;
    };
    let mut clock = Clock::Callback { now, user };
    // SAFETY: this function's contract is `decide_with`'s.
    unsafe { decide_with(ctl, state, state_len, budget, &mut clock, out) }
}

/// As `bas_decide`, with the cost model's deterministic counter (starting at 0) for the
/// cycles: `budget` is in modelled cycles (`bas_budget_for`), and the decision is the
/// same on every machine, the host runtime's `SimCounter` included.
///
/// # Safety
/// As `bas_decide` (without `now` and `user`).
#[no_mangle]
pub unsafe extern "C" fn bas_decide_modelled(
    ctl: *mut BasController,
    state: *const f32,
    state_len: usize,
    budget: u32,
    out: *mut BasDecision,
) -> BasStatus {
    let mut clock = Clock::Model(SimCounter::new());
    // SAFETY: this function's contract is `decide_with`'s.
    unsafe { decide_with(ctl, state, state_len, budget, &mut clock, out) }
}

/// As `bas_decide`, reading the Cortex-M DWT cycle counter (`DWT_CYCCNT`, 0xE0001004)
/// directly: no callback. Only on bare-metal ARM (ARMv7-M or ARMv8-M mainline: Cortex-M3,
/// M4, M7, M33, ...). The counter must be running (`bas_dwt_enable`, or the
/// application's own start-up); a stopped counter reads a constant, and then no budget
/// truncates.
///
/// # Safety
/// As `bas_decide` (without `now` and `user`), on a core with a DWT.
#[cfg(all(target_arch = "arm", target_os = "none"))]
#[no_mangle]
pub unsafe extern "C" fn bas_decide_dwt(
    ctl: *mut BasController,
    state: *const f32,
    state_len: usize,
    budget: u32,
    out: *mut BasDecision,
) -> BasStatus {
    let mut clock = Clock::Dwt;
    // SAFETY: this function's contract is `decide_with`'s.
    unsafe { decide_with(ctl, state, state_len, budget, &mut clock, out) }
}

/// Starts the DWT cycle counter: sets `TRCENA` in `DEMCR` and `CYCCNTENA` in
/// `DWT_CTRL` (read-modify-write; call it once at start-up, with no other code changing
/// these registers at the same time). Only on bare-metal ARM, as `bas_decide_dwt`.
///
/// # Safety
/// Must run on a core with a DWT, in privileged mode.
#[cfg(all(target_arch = "arm", target_os = "none"))]
#[no_mangle]
pub unsafe extern "C" fn bas_dwt_enable() {
    const DEMCR: *mut u32 = 0xE000_EDFC as *mut u32;
    const DWT_CTRL: *mut u32 = 0xE000_1000 as *mut u32;
    // SAFETY: architectural debug registers of ARMv7-M/ARMv8-M (the caller's contract),
    // written with volatile read-modify-writes.
    unsafe {
        core::ptr::write_volatile(DEMCR, core::ptr::read_volatile(DEMCR) | (1 << 24));
        core::ptr::write_volatile(DWT_CTRL, core::ptr::read_volatile(DWT_CTRL) | 1);
    }
}

/// The text of a status code: a static, NUL-terminated, one-line English string (for
/// the runtime's errors, the runtime's own message). Never NULL; an unknown code gives
/// `"unknown BAS status code"`.
#[no_mangle]
pub extern "C" fn bas_strerror(code: i32) -> *const c_char {
    #[cfg(feature = "panic-check-selftest")]
    {
        // A deliberate panic path: `check.sh --capi-selftest` expects the link to fail.
        let a = core::hint::black_box([1u8]);
        core::hint::black_box(a[core::hint::black_box(5usize)]);
    }
    message(code).as_ptr()
}

/// `size_of` the controller in the library as built: equal to `BAS_CONTROLLER_SIZE` of
/// a header that matches the library (a cheap start-up check for mixed builds).
#[no_mangle]
pub extern "C" fn bas_controller_size() -> usize {
    size_of::<BasController>()
}

/// `align_of` the controller in the library as built: equal to `BAS_CONTROLLER_ALIGN`
/// of a header that matches the library.
#[no_mangle]
pub extern "C" fn bas_controller_align() -> usize {
    align_of::<BasController>()
}

/// Bare metal: the panic handler a staticlib must have. No entry point can reach it
/// (`tools/panic-check/check.sh --capi` proves it at link time); if one ever did, it
/// would trap with a permanently undefined instruction (a HardFault).
#[cfg(all(target_os = "none", not(test), not(feature = "panic-check")))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        #[cfg(target_arch = "arm")]
        // SAFETY: `udf` only raises the undefined-instruction fault; it touches nothing.
        unsafe {
            core::arch::asm!("udf #0", options(nomem, nostack));
        }
    }
}

/// The panic handler of the link-time check: it calls a symbol defined nowhere, so a
/// link of the entry points fails if any of them can reach a panic.
#[cfg(all(target_os = "none", not(test), feature = "panic-check"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    extern "C" {
        /// Defined nowhere.
        fn bas_capi_panic_path_linked() -> !;
    }
    // SAFETY: never called in a passing check (the link fails if it is reachable).
    unsafe { bas_capi_panic_path_linked() }
}
