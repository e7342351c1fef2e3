//! The math kernel a policy was trained with, recorded in its blob.
//!
//! Both kernels use only IEEE-754 `f32` operations (`+ - * /`, a correctly rounded square
//! root, bit manipulation), so a feature value computed on the host equals, bit for bit,
//! the one computed on a Cortex-M4F.
//!
//! - `exact`: `exp` is `libm::expf`, bit for bit (the common range is an inlined copy of
//!   its algorithm with the `scalbnf` call replaced by an exact multiplication by a power
//!   of two; everything else calls `libm::expf` itself); `sqrt` is correctly rounded.
//! - `fast`: `exp` is [`exp_fast`], a range reduction to `2^f` on `[-1/2, 1/2]` and a
//!   degree-3 polynomial, relative error below `8e-5` everywhere it does not clamp
//!   (about 25 instructions on a Cortex-M4F against libm's 57); `sqrt` is the same
//!   correctly rounded square root as `exact` (one `vsqrt.f32` on a hard-float ARM, and
//!   exact, unlike an approximation). Until this version `fast` meant `micromath`, whose
//!   `exp` turned out *slower* than libm's on the M4F (86 instructions) and whose `sqrt`
//!   was off by up to 6%; a policy trained with the old `fast` kernel must be retrained.
//!
//! Off the microcontroller the bases evaluate their radial functions in batches through
//! [`MathKernel::exp_slice`]: [`exp_exact_slice`] is `exp_exact` written without branches
//! (libm's cases become selects), which the compiler runs in SIMD lanes; it equals
//! `exp_exact` on all 2^32 inputs (test `exp_exact_slice_is_exp_exact`, `--ignored`). On
//! the microcontroller, which has no SIMD for `f32`, the scalar functions run one at a time.
//!
//! The square root: on `target_arch = "arm"` with the hard-float ABI (`eabihf`, so an FPU
//! with `vsqrt.f32`) it is that one instruction, in a two-instruction `global_asm!` leaf
//! function (the only `unsafe` in the crate, besides the call to it); elsewhere `libm::sqrtf`, which is correctly rounded too
//! (and itself a single `sqrtss` on x86-64). IEEE-754 requires `sqrt` to be correctly
//! rounded, so both give the same bits for every input.

use serde::{Deserialize, Serialize};

/// Which implementation of `exp` and `sqrt` the basis functions use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MathKernel {
    /// `libm`'s `expf` (within 1 ulp), bit for bit, and a correctly rounded `sqrt`. The
    /// default.
    #[default]
    Exact,
    /// A fast `exp` (relative error below `8e-5`, see [`exp_fast`]) and the same
    /// correctly rounded `sqrt`, for tight cycle budgets. The error is harmless for a
    /// policy *trained* with this kernel, since features only need to be consistent.
    Fast,
}

impl MathKernel {
    /// `e^x`.
    #[inline]
    pub fn exp(self, x: f32) -> f32 {
        match self {
            MathKernel::Exact => exp_exact(x),
            MathKernel::Fast => exp_fast(x),
        }
    }

    /// `e^x` of every element of `x` into `out` (the shorter length): the same bits as
    /// [`exp`](Self::exp) element by element, in a form a compiler can vectorise.
    #[inline]
    pub fn exp_slice(self, x: &[f32], out: &mut [f32]) {
        match self {
            MathKernel::Exact => exp_exact_slice(x, out),
            MathKernel::Fast => out.iter_mut().zip(x).for_each(|(o, &x)| *o = exp_fast(x)),
        }
    }

    /// Square root (correctly rounded with both kernels).
    #[inline]
    pub fn sqrt(self, x: f32) -> f32 {
        sqrt(x)
    }

    /// The kernel's name as written on the command line and in `inspect`.
    pub fn name(self) -> &'static str {
        match self {
            MathKernel::Exact => "exact",
            MathKernel::Fast => "fast",
        }
    }
}

/// The correctly rounded square root: `vsqrt.f32` on hard-float ARM.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline(always)]
#[allow(unsafe_code)]
pub fn sqrt(x: f32) -> f32 {
    // SAFETY: `bas_runtime_vsqrt_f32` (below) is a leaf function that follows the
    // AAPCS-VFP calling convention of `extern "C"` on `eabihf` (argument and result in
    // `s0`), touches no memory, no stack and no other register, and is defined for every
    // input (`vsqrt.f32` is total: NaN in, NaN out; negative in, NaN out).
    unsafe { arm::bas_runtime_vsqrt_f32(x) }
}

/// The one piece of assembly in the crate: a two-instruction leaf function. Inline `asm!`
/// would save the call, but rustc accepts an FPU register operand only with the
/// (unstable on ARM) `vfp2` target feature, which `thumbv7em-none-eabihf` does not
/// declare to rustc even though its FPU (FPv4-SP) has `vsqrt.f32`.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
mod arm {
    core::arch::global_asm!(
        ".section .text.bas_runtime_vsqrt_f32,\"ax\",%progbits",
        ".global bas_runtime_vsqrt_f32",
        ".type bas_runtime_vsqrt_f32,%function",
        ".p2align 1",
        ".thumb",
        ".thumb_func",
        "bas_runtime_vsqrt_f32:",
        // vsqrt.f32 s0, s0 (encoding T1, 0xeeb1_0ac0), spelled out because `global_asm!`
        // is assembled without the target's FPU features.
        ".inst.w 0xeeb10ac0",
        "bx lr",
        ".size bas_runtime_vsqrt_f32, . - bas_runtime_vsqrt_f32",
    );

    extern "C" {
        /// `vsqrt.f32 s0, s0; bx lr`.
        pub(super) fn bas_runtime_vsqrt_f32(x: f32) -> f32;
    }
}

/// The correctly rounded square root: `libm::sqrtf` (a `sqrtss` on x86-64).
#[cfg(not(any(feature = "std", all(target_arch = "arm", target_abi = "eabihf"))))]
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

/// The correctly rounded square root: with `std`, `f32::sqrt`, the same bits as
/// `libm::sqrtf` (IEEE-754 rounds a square root correctly) but an operation the compiler
/// knows, so it can evaluate several at once in SIMD lanes (`sqrtps`) where `libm`'s
/// per-call intrinsic keeps it scalar.
#[cfg(all(feature = "std", not(all(target_arch = "arm", target_abi = "eabihf"))))]
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    x.sqrt()
}

// libm 0.2's constants, by their bits.
const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
const P1: f32 = f32::from_bits(0x3e2a_aa8f);
const P2: f32 = f32::from_bits(0xbb35_5215);

/// `libm::expf(x)`, bit for bit, with the common case inlined.
///
/// For `|x| < 87.33` (where `libm` would neither overflow nor underflow) this is libm
/// 0.2's (FreeBSD's) algorithm operation for operation, except that the final
/// `scalbnf(y, k)` is `y * 2^k` with `2^k` built from its bits: `k` is in `[-126, 126]`
/// there, so `2^k` is a normal `f32` and the product is the single rounding `scalbnf`
/// does. Everything else (overflow, underflow, NaN) is `libm::expf` itself. The test
/// `exp_exact_is_libm` compares the two on every `f32` with `|x| < 88` when run with
/// `--ignored`, and on a sample otherwise.
#[inline]
pub fn exp_exact(x: f32) -> f32 {
    exp_exact_signed(x, x.to_bits() >> 31 != 0)
}

/// [`exp_exact`] of an `x` whose sign bit is set (`-0.0` and below) or NaN, as every
/// radial function's argument is, bit for bit: the sign is known, so its choices are
/// made at compile time (test `exp_exact_nonpositive_is_exp_exact`). For a positive `x`
/// it is wrong; only the radial loop calls it.
#[inline]
pub(crate) fn exp_exact_nonpositive(x: f32) -> f32 {
    exp_exact_signed(x, true)
}

/// The body of [`exp_exact`], with `neg` the sign of `x` (NaN takes libm's path either
/// way).
#[inline(always)]
fn exp_exact_signed(x: f32, neg: bool) -> f32 {
    let hx = x.to_bits() & 0x7fff_ffff;
    if hx >= 0x42ae_ac50 {
        // |x| >= 87.33 or NaN: overflow, underflow and NaN handling stay libm's.
        return libm::expf(x);
    }
    // Argument reduction, as libm: x = k ln2 + r, |r| <= ln2 / 2.
    let (k, hi, lo) = if hx > 0x3eb1_7218 {
        let k: i32 = if hx > 0x3f85_1592 {
            (INV_LN2 * x + if neg { -0.5 } else { 0.5 }) as i32
        } else if neg {
            -1
        } else {
            1
        };
        let kf = k as f32;
        (k, x - kf * LN2_HI, kf * LN2_LO)
    } else if hx > 0x3900_0000 {
        (0, x, 0.0)
    } else {
        return 1.0 + x;
    };
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (P1 + rr * P2);
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    if k == 0 {
        return y;
    }
    // k in [-126, 126] here: 2^k is a normal f32 and y * 2^k rounds once, as scalbnf.
    y * f32::from_bits(((k + 127) as u32) << 23)
}

/// [`exp_exact`] of every element of `x` into `out` (the shorter length), the same bits,
/// written without branches so that a compiler can run several lanes at once (SSE on
/// x86-64: about 3 times the throughput of the scalar loop).
///
/// Why the branches can go: libm's `k = 0` case (`|x| <= ln2 / 2`) is the general formula
/// with `k = 0` (`x - 0 * ln2_hi` is `x`, `0 * ln2_lo` is `+0`, `y * 2^0` is `y`), so only
/// the choice of `k` and the tiny-argument result `1 + x` are selects. Arguments outside
/// the common range (`|x| >= 87.33`, NaN) are redone with [`exp_exact`] afterwards.
pub fn exp_exact_slice(x: &[f32], out: &mut [f32]) {
    let mut rare = false;
    for (o, &x) in out.iter_mut().zip(x) {
        let bits = x.to_bits();
        let hx = bits & 0x7fff_ffff;
        rare |= hx >= 0x42ae_ac50;
        let neg = bits >> 31 != 0;
        let half = if neg { -0.5 } else { 0.5 };
        let one = if neg { -1 } else { 1 };
        // Saturating in Rust, and in range wherever it is selected.
        let k_big = (INV_LN2 * x + half) as i32;
        let k = if hx > 0x3f85_1592 {
            k_big
        } else if hx > 0x3eb1_7218 {
            one
        } else {
            0
        };
        let kf = k as f32;
        let hi = x - kf * LN2_HI;
        let lo = kf * LN2_LO;
        let r = hi - lo;
        let rr = r * r;
        let c = r - rr * (P1 + rr * P2);
        let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
        // k clamped so that the (unselected) scale of a rare lane stays a valid float.
        let kc = k.clamp(-126, 126);
        let y = y * f32::from_bits(((kc + 127) as u32) << 23);
        *o = if hx > 0x3900_0000 { y } else { 1.0 + x };
    }
    if rare {
        for (o, &x) in out.iter_mut().zip(x) {
            if x.to_bits() & 0x7fff_ffff >= 0x42ae_ac50 {
                *o = exp_exact(x);
            }
        }
    }
}

/// `log2(e)` rounded to `f32`.
const LOG2_E: f32 = core::f32::consts::LOG2_E;
/// `1.5 * 2^23`: adding it to `|t| < 2^22` rounds `t` to an integer (ties to even) in the
/// low mantissa bits.
const ROUND: f32 = 12_582_912.0;
/// Minimax (relative error) cubic for `2^f` on `[-1/2, 1/2]` by Remez exchange, the
/// coefficients rounded to `f32`; `exp_fast_accuracy` checks the bound.
const E0: f32 = 0.999_928_06;
const E1: f32 = 0.693_260_97;
const E2: f32 = 0.242_611_13;
const E3: f32 = 0.055_171_67;

/// The `fast` kernel's `e^x`: `2^t` with `t = x log2(e)` clamped to `[-125, 127]`, split
/// into `k + f` with `k = round(t)`, and `2^f` from a cubic; `2^k` is added to the
/// exponent bits.
///
/// Accuracy: relative error below `8e-5` for `x` in about `[-86.6, 88.0]` (`exp(0)` is
/// `0.99993`, not 1); below that range the result is `2^-125`-ish instead of smaller
/// (harmless for a feature) and above it about `2^127`. Monotone only up to the
/// polynomial's error. Pure `f32` arithmetic and integer bit operations, so the same bits
/// on every IEEE-754 machine; NaN gives a tiny positive value, never NaN.
#[inline]
pub fn exp_fast(x: f32) -> f32 {
    let t = x * LOG2_E;
    // Written so that NaN takes the lower clamp.
    let t = if t > -125.0 { t } else { -125.0 };
    let t = if t < 127.0 { t } else { 127.0 };
    exp2_fast_clamped(t)
}

/// [`exp_fast`] of an `x` that is `<= 0` or NaN, as every radial function's argument is,
/// bit for bit: the upper clamp, which such an `x` never reaches, is left out (test
/// `exp_fast_nonpositive_is_exp_fast`).
#[inline]
pub(crate) fn exp_fast_nonpositive(x: f32) -> f32 {
    let t = x * LOG2_E;
    let t = if t > -125.0 { t } else { -125.0 };
    exp2_fast_clamped(t)
}

/// `2^t` for `t` in `[-125, 127]`, the body of [`exp_fast`].
#[inline(always)]
fn exp2_fast_clamped(t: f32) -> f32 {
    let r = t + ROUND;
    // Same binade as ROUND, so the bit difference is the integer k, and r - ROUND is exact.
    let k = r.to_bits() as i32 - ROUND.to_bits() as i32;
    let f = t - (r - ROUND);
    let p = E0 + f * (E1 + f * (E2 + f * E3));
    // p in [0.707, 1.415], k in [-125, 127]: the exponent stays in [1, 254].
    f32::from_bits((p.to_bits() as i32).wrapping_add(k << 23) as u32)
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn kernels_agree_roughly() {
        for x in [-3.0f32, -1.0, -0.1, 0.0, 0.5] {
            let (e, f) = (MathKernel::Exact.exp(x), MathKernel::Fast.exp(x));
            assert!((e - f).abs() <= 1e-4 * e, "exp({x}): {e} vs {f}");
        }
        for x in [0.0f32, 0.25, 1.0, 2.0, 9.0] {
            assert_eq!(MathKernel::Exact.sqrt(x), libm::sqrtf(x));
            assert_eq!(MathKernel::Fast.sqrt(x), libm::sqrtf(x));
        }
        assert_eq!(MathKernel::Exact.sqrt(2.0), core::f32::consts::SQRT_2);
    }

    fn check_exact(x: f32) {
        let (a, b) = (exp_exact(x), libm::expf(x));
        assert!(
            a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
            "exp_exact({x:e} = {:#x}) = {a:e}, libm {b:e}",
            x.to_bits()
        );
    }

    #[test]
    fn sqrt_is_libm_on_a_sample() {
        // Whichever implementation this build uses (f32::sqrt with `std`), the bits are
        // libm's: both are correctly rounded. NaN payloads aside, every 991st pattern.
        let mut b = 0u32;
        while let Some(n) = b.checked_add(991) {
            let x = f32::from_bits(b);
            let (got, want) = (sqrt(x), libm::sqrtf(x));
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{x:e}"
            );
            b = n;
        }
    }

    #[test]
    fn exp_exact_is_libm_on_a_sample() {
        // Every 997th bit pattern: about 4.3 million inputs of every sign and exponent.
        let mut b = 0u32;
        while let Some(n) = b.checked_add(997) {
            check_exact(f32::from_bits(b));
            b = n;
        }
        for x in [
            0.0f32,
            -0.0,
            87.33,
            -87.33,
            88.0,
            -104.0,
            f32::NAN,
            f32::INFINITY,
        ] {
            check_exact(x);
        }
    }

    #[test]
    #[ignore = "every f32: about a minute; run with --ignored after touching exp_exact"]
    fn exp_exact_is_libm() {
        for b in 0..=u32::MAX {
            check_exact(f32::from_bits(b));
        }
    }

    /// `exp_exact_slice` against `exp_exact` on the bit patterns from `first` in steps of
    /// `step`, a few thousand at a time so that every lane position sees every case.
    fn check_slice(step: u32) {
        let mut xs = std::vec::Vec::with_capacity(4099);
        let mut out = std::vec![0f32; 4099];
        let mut b = 0u32;
        loop {
            xs.clear();
            while xs.len() < 4099 {
                xs.push(f32::from_bits(b));
                match b.checked_add(step) {
                    Some(n) => b = n,
                    None => break,
                }
            }
            exp_exact_slice(&xs, &mut out);
            for (&x, &y) in xs.iter().zip(&out) {
                let want = exp_exact(x);
                assert!(
                    y.to_bits() == want.to_bits() || (y.is_nan() && want.is_nan()),
                    "exp_exact_slice({x:e} = {:#x}) = {y:e}, exp_exact {want:e}",
                    x.to_bits()
                );
            }
            if xs.len() < 4099 {
                return;
            }
        }
    }

    #[test]
    fn exp_exact_slice_is_exp_exact_on_a_sample() {
        check_slice(997);
        let edges = [
            0.0f32, -0.0, 87.33, -87.33, 0.3466, -0.3466, 1.0397, -1.0397, 1e-5, -1e-5,
        ];
        let mut out = [0f32; 10];
        exp_exact_slice(&edges, &mut out);
        for (&x, &y) in edges.iter().zip(&out) {
            assert_eq!(y.to_bits(), exp_exact(x).to_bits(), "{x}");
        }
    }

    #[test]
    #[ignore = "every f32: about a minute; run with --ignored after touching exp_exact_slice"]
    fn exp_exact_slice_is_exp_exact() {
        check_slice(1);
    }

    /// Every `f32` with the sign bit set when run with `--ignored` (about 2^31), a
    /// stride through them otherwise, and NaN.
    fn check_exact_nonpositive(stride: u32) {
        let mut bits = 0x8000_0000u32;
        loop {
            let x = f32::from_bits(bits);
            let (a, b) = (exp_exact_nonpositive(x), exp_exact(x));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{x:e}: {a:e} vs {b:e}"
            );
            match bits.checked_add(stride) {
                Some(b) => bits = b,
                None => break,
            }
        }
        assert!(exp_exact_nonpositive(f32::NAN).is_nan());
    }

    #[test]
    fn exp_exact_nonpositive_is_exp_exact() {
        check_exact_nonpositive(89);
    }

    #[test]
    #[ignore = "every negative f32: about a minute in release"]
    fn exp_exact_nonpositive_is_exp_exact_everywhere() {
        check_exact_nonpositive(1);
    }

    #[test]
    fn exp_fast_nonpositive_is_exp_fast() {
        // Every non-positive f32 from -0 down to -inf, a stride through the rest, and NaN.
        let mut bits = 0x8000_0000u32;
        while bits <= 0xff80_0000 {
            let x = f32::from_bits(bits);
            assert_eq!(
                exp_fast_nonpositive(x).to_bits(),
                exp_fast(x).to_bits(),
                "{x:e}"
            );
            bits = bits.saturating_add(97);
        }
        for x in [
            0.0,
            -0.0,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::MIN_POSITIVE,
            -1.0e-45,
        ] {
            assert_eq!(
                exp_fast_nonpositive(x).to_bits(),
                exp_fast(x).to_bits(),
                "{x:e}"
            );
        }
    }

    #[test]
    fn exp_fast_accuracy() {
        let mut worst = 0.0f64;
        let mut x = -86.0f32;
        while x < 88.0 {
            let want = (x as f64).exp();
            let got = exp_fast(x) as f64;
            worst = worst.max(((got - want) / want).abs());
            x += 0.000_37;
        }
        assert!(worst < 8e-5, "worst relative error {worst:e}");
        assert!(exp_fast(-1.0e9) > 0.0 && exp_fast(-1.0e9) < 1.0e-37);
        assert!(exp_fast(f32::NAN) < 1.0e-37);
        assert!(exp_fast(f32::NEG_INFINITY) >= 0.0);
        assert!(exp_fast(1.0e9).is_finite());
    }
}
