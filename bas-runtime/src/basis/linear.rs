//! The dot kernel of the linear bases (RBF grid, polynomials): each block's value as
//! the features times that block's weights, in feature order, chunk by chunk.

/// Features buffered before their weights are applied, per block.
const CHUNK: usize = 16;

/// [`LinearValues`](crate::greedy::LinearValues)'s arithmetic, restructured for speed: features are buffered
/// [`CHUNK`] at a time and each block then runs over its contiguous slice of weights
/// (one bounds check per chunk, none per weight, the running sum in a register). Every
/// block's value is still `((0 + w0 phi0) + w1 phi1) + ...` in feature order, so the bits
/// equal `LinearValues`'s (which the trainer uses on cached features); only the order in
/// which *different* blocks are advanced changes, and blocks do not interact.
pub(super) struct Chunked<'o, 'w> {
    out: &'o mut [f32],
    weights: &'w [u8],
    features: usize,
    buf: [f32; CHUNK],
    n: usize,
    j: usize,
}

impl<'o, 'w> Chunked<'o, 'w> {
    #[inline]
    pub(super) fn new(out: &'o mut [f32], weights: &'w [u8], features: usize) -> Self {
        out.iter_mut().for_each(|o| *o = 0.0);
        Chunked {
            out,
            weights,
            features,
            buf: [0.0; CHUNK],
            n: 0,
            j: 0,
        }
    }

    #[inline]
    pub(super) fn push(&mut self, phi: f32) {
        if let Some(slot) = self.buf.get_mut(self.n) {
            *slot = phi;
        }
        self.n += 1;
        if self.n >= CHUNK {
            dot_chunk(self.out, self.weights, self.features, &self.buf, self.j);
            self.j += CHUNK;
            self.n = 0;
        }
    }

    #[inline]
    pub(super) fn finish(self) {
        if let Some(phis) = self.buf.get(..self.n) {
            dot_chunk(self.out, self.weights, self.features, phis, self.j);
        }
    }
}

/// Adds features `j..j + phis.len()` times their weights to every block's running sum.
#[inline(never)]
fn dot_chunk(out: &mut [f32], weights: &[u8], features: usize, phis: &[f32], j: usize) {
    let stride = features.saturating_mul(4);
    let mut off = j.saturating_mul(4);
    for o in out.iter_mut() {
        let end = off.saturating_add(phis.len() * 4);
        let w = weights.get(off..end).unwrap_or(&[]);
        let mut acc = *o;
        for (c, &phi) in w.chunks_exact(4).zip(phis) {
            if let &[a, b, c, d] = c {
                acc += f32::from_le_bytes([a, b, c, d]) * phi;
            }
        }
        *o = acc;
        off = off.saturating_add(stride);
    }
}
