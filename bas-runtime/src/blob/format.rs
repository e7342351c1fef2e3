//! The wire format's two halves besides the body: the CRC-32 trailer, and postcard's
//! reader kept out of line (loading is cold code).

use serde::Deserialize;

/// On bare-metal targets the CRC is computed bit by bit (`crc::NoTable`): no 1 KiB table
/// in flash, about 8x slower, which only matters once, at load (a 300-byte pendulum blob
/// in about 20,000 instructions). Hosted targets keep the byte-wise table.
#[cfg(target_os = "none")]
const CRC: crc::Crc<u32, crc::NoTable> = crc::Crc::<u32, crc::NoTable>::new(&crc::CRC_32_ISO_HDLC);
#[cfg(not(target_os = "none"))]
const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// The CRC-32 used by the blob trailer.
#[cfg(not(target_os = "none"))]
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC.checksum(bytes)
}

/// The CRC-32 used by the blob trailer. On bare metal one byte at a time through a
/// function that is not inlined: the crate's bitwise loop, unrolled four bytes at a time
/// by the optimiser, is about 880 bytes of flash for code that runs once per load.
#[cfg(target_os = "none")]
pub fn crc32(bytes: &[u8]) -> u32 {
    #[inline(never)]
    fn byte(digest: &mut crc::Digest<'_, u32, crc::NoTable>, b: &u8) {
        digest.update(core::slice::from_ref(b));
    }
    let mut digest = CRC.digest();
    for b in bytes {
        byte(&mut digest, b);
    }
    digest.finalize()
}

/// `postcard::take_from_bytes` through [`OutOfLine`]: the same decoding, one copy of the
/// byte reader instead of one inlined at every field.
pub(super) fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> postcard::Result<(T, &'a [u8])> {
    let mut de =
        postcard::Deserializer::from_flavor(OutOfLine(postcard::de_flavors::Slice::new(bytes)));
    let t = T::deserialize(&mut de)?;
    Ok((t, de.finalize()?))
}

/// postcard's slice flavor with its two readers kept out of line. Loading is cold code
/// (once per policy); postcard inlines `pop` and `try_take_n`, with the varint loops
/// around them, into every field of every blob type, which costs flash and buys nothing.
struct OutOfLine<'de>(postcard::de_flavors::Slice<'de>);

impl<'de> postcard::de_flavors::Flavor<'de> for OutOfLine<'de> {
    type Remainder = &'de [u8];
    type Source = &'de [u8];

    #[inline(never)]
    fn pop(&mut self) -> postcard::Result<u8> {
        self.0.pop()
    }

    fn size_hint(&self) -> Option<usize> {
        self.0.size_hint()
    }

    // The re-slice to `ct` is inlined so that the optimiser still sees the length
    // (postcard copies fixed-size reads, `f32`, out of the slice; without it that copy
    // keeps a length-mismatch panic path, which tools/panic-check rejects).
    #[inline]
    fn try_take_n(&mut self, ct: usize) -> postcard::Result<&'de [u8]> {
        #[inline(never)]
        fn take<'de>(
            s: &mut postcard::de_flavors::Slice<'de>,
            ct: usize,
        ) -> postcard::Result<&'de [u8]> {
            s.try_take_n(ct)
        }
        take(&mut self.0, ct)?
            .get(..ct)
            .ok_or(postcard::Error::DeserializeUnexpectedEnd)
    }

    fn finalize(self) -> postcard::Result<&'de [u8]> {
        self.0.finalize()
    }
}
