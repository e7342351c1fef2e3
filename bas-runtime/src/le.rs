//! Borrowed little-endian arrays: how a blob's numbers are read in place from flash.
//!
//! Weights are stored as raw little-endian bytes rather than as postcard sequences of
//! `f32`, so that loading is a length check and every later read is a 4-byte load from
//! the blob itself: nothing is copied into RAM, and no alignment is assumed.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::Error;

/// A borrowed array of little-endian `f32`s inside a policy blob.
///
/// Reads never panic: an index past the end reads as `0.0` (loading has already checked
/// every length, so a validated policy never does that).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct F32s<'a> {
    bytes: &'a [u8],
}

impl<'a> F32s<'a> {
    /// Wraps raw bytes, checking that they hold whole, finite `f32`s.
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, Error> {
        if bytes.len() % 4 != 0 {
            return Err(Error::Malformed);
        }
        let view = F32s { bytes };
        if view.iter().all(f32::is_finite) {
            Ok(view)
        } else {
            Err(Error::NonFinite)
        }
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

    /// Value `i`, or `0.0` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match i
            .checked_mul(4)
            .and_then(|s| self.bytes.get(s..s.checked_add(4)?))
        {
            Some(&[a, b, c, d]) => f32::from_le_bytes([a, b, c, d]),
            _ => 0.0,
        }
    }

    /// The values from `start`, `len` of them (clipped to what exists).
    #[inline]
    pub fn sub(&self, start: usize, len: usize) -> F32s<'a> {
        let s = start.saturating_mul(4).min(self.bytes.len());
        let e = start
            .saturating_add(len)
            .saturating_mul(4)
            .min(self.bytes.len());
        F32s {
            bytes: self.bytes.get(s..e).unwrap_or(&[]),
        }
    }

    /// All values in order.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = f32> + 'a {
        self.bytes.chunks_exact(4).map(|c| match *c {
            [a, b, c, d] => f32::from_le_bytes([a, b, c, d]),
            _ => 0.0,
        })
    }

    /// The raw bytes.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

impl Serialize for F32s<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.bytes)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for F32s<'a> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Finiteness is checked by the policy's `new_checked`, which knows what each
        // array is for; here we only borrow.
        let bytes = <&'a [u8]>::deserialize(d)?;
        Ok(F32s { bytes })
    }
}

/// A borrowed array of little-endian `u32`s inside a policy blob.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct U32s<'a> {
    bytes: &'a [u8],
}

impl<'a> U32s<'a> {
    /// Wraps raw bytes, checking that they hold whole `u32`s.
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, Error> {
        if bytes.len() % 4 != 0 {
            return Err(Error::Malformed);
        }
        Ok(U32s { bytes })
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

    /// Value `i`, or `0` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> u32 {
        match i
            .checked_mul(4)
            .and_then(|s| self.bytes.get(s..s.checked_add(4)?))
        {
            Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
            _ => 0,
        }
    }

    /// All values in order.
    pub fn iter(&self) -> impl Iterator<Item = u32> + 'a {
        self.bytes.chunks_exact(4).map(|c| match *c {
            [a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => 0,
        })
    }

    /// The raw bytes.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

impl Serialize for U32s<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.bytes)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for U32s<'a> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bytes = <&'a [u8]>::deserialize(d)?;
        Ok(U32s { bytes })
    }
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
        assert_eq!(F32s::new_checked(&[0, 0, 0]), Err(Error::Malformed));
        assert_eq!(
            F32s::new_checked(&f32::NAN.to_le_bytes()),
            Err(Error::NonFinite)
        );
        assert_eq!(
            F32s::new_checked(&f32::INFINITY.to_le_bytes()),
            Err(Error::NonFinite)
        );
        assert_eq!(U32s::new_checked(&[1, 2]), Err(Error::Malformed));
        assert_eq!(U32s::new_checked(&7u32.to_le_bytes()).unwrap().get(0), 7);
    }
}
