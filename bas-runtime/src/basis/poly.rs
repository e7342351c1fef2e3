//! What a polynomial basis (section 5.2) computes; built with the `poly` feature.

use super::linear::Chunked;
use super::{Kind, Poly, MAX_EXPONENT, MAX_FEATURES, MAX_INPUTS};
use crate::le::F32s;
use crate::math::MathKernel;
use crate::LoadError;

impl Poly<'_> {
    fn check(&self) -> Result<(), LoadError> {
        let n = self.inputs();
        if n == 0
            || n > MAX_INPUTS
            || self.exponents.is_empty()
            || !self.exponents.len().is_multiple_of(n)
        {
            return Err(LoadError::Monomial);
        }
        if self.terms() > MAX_FEATURES || self.exponents.iter().any(|&e| e > MAX_EXPONENT) {
            return Err(LoadError::Monomial);
        }
        Ok(())
    }

    #[inline]
    fn for_each_feature(&self, z: &[f32], mut f: impl FnMut(f32)) {
        for term in self.exponents.chunks_exact(self.inputs().max(1)) {
            let mut v = 1.0f32;
            for (&x, &e) in z.iter().zip(term) {
                for _ in 0..e {
                    v *= x;
                }
            }
            f(v);
        }
    }
}

impl Kind for Poly<'_> {
    fn check(&self, _blocks: usize, _group: usize) -> Result<u32, LoadError> {
        Poly::check(self).map(|_| 0)
    }

    #[inline]
    fn for_each_feature(&self, z: &[f32], _kernel: MathKernel, f: impl FnMut(f32)) {
        Poly::for_each_feature(self, z, f)
    }

    #[inline]
    fn values(&self, z: &[f32], _kernel: MathKernel, weights: F32s<'_>, out: &mut [f32]) {
        poly_values(self, z, weights.as_bytes(), out)
    }
}

// Not inlined, so that its locals take stack only while it runs.
#[inline(never)]
fn poly_values(p: &Poly<'_>, z: &[f32], weights: &[u8], out: &mut [f32]) {
    let mut acc = Chunked::new(out, weights, p.terms());
    p.for_each_feature(z, |phi| acc.push(phi));
    acc.finish();
}
