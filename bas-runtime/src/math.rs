//! The math kernel a policy was trained with, recorded in its blob.
//!
//! Both kernels are pure Rust and use only IEEE-754 `f32` operations, so a feature value
//! computed on the host equals, bit for bit, the one computed on a Cortex-M4F.

use serde::{Deserialize, Serialize};

/// Which implementation of `exp` and `sqrt` the basis functions use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MathKernel {
    /// `libm`: correctly rounded `sqrt`, `exp` within 1 ulp. The default.
    #[default]
    Exact,
    /// `micromath`: fast approximations for tight cycle budgets. Their error is large
    /// (`sqrt` up to about 6%, `exp` a few percent), which is harmless for a policy
    /// *trained* with this kernel, since features only need to be consistent.
    Fast,
}

impl MathKernel {
    /// `e^x`.
    #[inline]
    pub fn exp(self, x: f32) -> f32 {
        match self {
            MathKernel::Exact => libm::expf(x),
            MathKernel::Fast => <f32 as micromath::F32Ext>::exp(x),
        }
    }

    /// Square root.
    #[inline]
    pub fn sqrt(self, x: f32) -> f32 {
        match self {
            MathKernel::Exact => libm::sqrtf(x),
            MathKernel::Fast => <f32 as micromath::F32Ext>::sqrt(x),
        }
    }

    /// The kernel's name as written on the command line and in `inspect`.
    pub fn name(self) -> &'static str {
        match self {
            MathKernel::Exact => "exact",
            MathKernel::Fast => "fast",
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn kernels_agree_roughly() {
        for x in [-3.0f32, -1.0, -0.1, 0.0, 0.5] {
            let (e, f) = (MathKernel::Exact.exp(x), MathKernel::Fast.exp(x));
            assert!((e - f).abs() <= 0.05 * e, "exp({x}): {e} vs {f}");
        }
        for x in [0.0f32, 0.25, 1.0, 2.0, 9.0] {
            let (e, f) = (MathKernel::Exact.sqrt(x), MathKernel::Fast.sqrt(x));
            assert!((e - f).abs() <= 0.07 * e + 1e-6, "sqrt({x}): {e} vs {f}");
        }
        assert_eq!(MathKernel::Exact.sqrt(2.0), core::f32::consts::SQRT_2);
    }
}
