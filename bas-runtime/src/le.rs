//! Borrowed little-endian arrays: how a blob's numbers are read in place from flash.
//!
//! Weights are stored as raw little-endian bytes rather than as postcard sequences of
//! `f32`, so that loading is a length check and every later read is a 4-byte load from
//! the blob itself: nothing is copied into RAM, and no alignment is assumed.

use core::marker::PhantomData;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::LoadError;

/// A 4-byte number a blob stores little-endian.
pub trait Word: Copy {
    /// What a read past the end gives.
    const ZERO: Self;
    /// Decodes little-endian bytes.
    fn from_le(bytes: [u8; 4]) -> Self;
}

impl Word for f32 {
    const ZERO: f32 = 0.0;
    #[inline]
    fn from_le(bytes: [u8; 4]) -> f32 {
        f32::from_le_bytes(bytes)
    }
}

impl Word for u32 {
    const ZERO: u32 = 0;
    #[inline]
    fn from_le(bytes: [u8; 4]) -> u32 {
        u32::from_le_bytes(bytes)
    }
}

/// A borrowed array of little-endian words inside a policy blob.
///
/// Reads never panic: an index past the end reads as zero (loading has already checked
/// every length, so a validated policy never does that).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Le<'a, T> {
    bytes: &'a [u8],
    word: PhantomData<T>,
}

/// Little-endian `f32`s: weights, levels, thresholds.
pub type F32s<'a> = Le<'a, f32>;
/// Little-endian `u32`s: tree roots.
pub type U32s<'a> = Le<'a, u32>;

impl<T> Default for Le<'_, T> {
    fn default() -> Self {
        Le {
            bytes: &[],
            word: PhantomData,
        }
    }
}

impl<'a> Le<'a, f32> {
    /// Wraps raw bytes, checking that they hold whole, finite `f32`s.
    ///
    /// Not inlined: loading calls it for every array of numbers, and one copy of the
    /// finiteness loop is enough for code that runs once per policy.
    #[inline(never)]
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, LoadError> {
        let view = Self::whole(bytes)?;
        if view.iter().all(f32::is_finite) {
            Ok(view)
        } else {
            Err(LoadError::NonFinite)
        }
    }
}

impl<'a> Le<'a, u32> {
    /// Wraps raw bytes, checking that they hold whole `u32`s.
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, LoadError> {
        Self::whole(bytes)
    }
}

impl<'a, T: Word> Le<'a, T> {
    fn whole(bytes: &'a [u8]) -> Result<Self, LoadError> {
        if !bytes.len().is_multiple_of(4) {
            return Err(LoadError::Malformed);
        }
        Ok(Le {
            bytes,
            word: PhantomData,
        })
    }

    /// Number of values.
    #[inline]
    pub fn len(&self) -> usize {
        self.bytes.len() / 4
    }

    /// `true` when there are no values.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// Value `i`, or zero past the end.
    #[inline]
    pub fn get(&self, i: usize) -> T {
        match i
            .checked_mul(4)
            .and_then(|s| self.bytes.get(s..s.checked_add(4)?))
        {
            Some(&[a, b, c, d]) => T::from_le([a, b, c, d]),
            _ => T::ZERO,
        }
    }

    /// The values from `start`, `len` of them (clipped to what exists).
    #[inline]
    pub fn sub(&self, start: usize, len: usize) -> Self {
        let s = start.saturating_mul(4).min(self.bytes.len());
        let e = start
            .saturating_add(len)
            .saturating_mul(4)
            .min(self.bytes.len());
        Le {
            bytes: self.bytes.get(s..e).unwrap_or(&[]),
            word: PhantomData,
        }
    }

    /// All values in order.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = T> + 'a {
        self.bytes.chunks_exact(4).map(|c| match *c {
            [a, b, c, d] => T::from_le([a, b, c, d]),
            _ => T::ZERO,
        })
    }

    /// The raw bytes.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

impl<T> Serialize for Le<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.bytes)
    }
}

impl<'de: 'a, 'a, T> Deserialize<'de> for Le<'a, T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Contents (finiteness, lengths) are checked by the policy's `new_checked`,
        // which knows what each array is for; here we only borrow.
        let bytes = <&'a [u8]>::deserialize(d)?;
        Ok(Le {
            bytes,
            word: PhantomData,
        })
    }
}

/// A borrowed byte array written as postcard bytes (a length then the raw bytes): the
/// encoding serde gives a `[u8]` sequence, without a call per byte.
pub(crate) fn raw_bytes<S: Serializer>(bytes: &&[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(bytes)
}

/// Little-endian bytes of `f32`s, for the writer.
#[cfg(any(test, feature = "alloc"))]
pub(crate) fn f32_bytes(values: &[f32]) -> alloc::vec::Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Little-endian bytes of `u32`s, for the writer.
#[cfg(any(test, feature = "alloc"))]
pub(crate) fn u32_bytes(values: &[u32]) -> alloc::vec::Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod test {
    use super::*;

    #[test]
    fn reads_in_place_and_never_panics() {
        let bytes = [0u8, 0, 128, 63, 0, 0, 0, 64]; // 1.0, 2.0
        let v = F32s::new_checked(&bytes).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v.get(0), 1.0);
        assert_eq!(v.get(1), 2.0);
        assert_eq!(v.get(2), 0.0);
        assert_eq!(v.get(usize::MAX), 0.0);
        assert_eq!(v.sub(1, 5).len(), 1);
        assert_eq!(v.sub(usize::MAX, usize::MAX).len(), 0);
    }

    #[test]
    fn rejects_partial_and_non_finite() {
        assert_eq!(F32s::new_checked(&[0, 0, 0]), Err(LoadError::Malformed));
        assert_eq!(
            F32s::new_checked(&f32::NAN.to_le_bytes()),
            Err(LoadError::NonFinite)
        );
        assert_eq!(
            F32s::new_checked(&f32::INFINITY.to_le_bytes()),
            Err(LoadError::NonFinite)
        );
        assert_eq!(U32s::new_checked(&[1, 2]), Err(LoadError::Malformed));
        assert_eq!(U32s::new_checked(&7u32.to_le_bytes()).unwrap().get(0), 7);
    }
}
