//! The one error type of the runtime.

use core::fmt;

/// Everything that can go wrong when loading a policy blob or asking it for a decision.
///
/// Unit variants only, so the enum is `Copy`, costs one byte and needs no allocation; the
/// [`Display`](fmt::Display) text is one line that names the problem for a person.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Error {
    /// The bytes do not start with the blob magic `BASP`.
    BadMagic,
    /// The blob was written by a format version this runtime does not read.
    UnsupportedVersion,
    /// The blob is shorter than its own fields say it is.
    Truncated,
    /// The CRC-32 at the end of the blob does not match its contents.
    Checksum,
    /// The blob's fields do not decode (a bad enum tag, a bad varint, invalid UTF-8, ...).
    Malformed,
    /// There are bytes between the last field and the checksum.
    TrailingBytes,
    /// The domain name is empty or longer than [`MAX_DOMAIN_LEN`](crate::MAX_DOMAIN_LEN).
    DomainName,
    /// The state dimension is zero or above [`MAX_STATE`](crate::MAX_STATE).
    StateDim,
    /// The discount factor is not a number in `[0, 1]`.
    Discount,
    /// There are no action variables, or more than [`MAX_ACTIONS`](crate::MAX_ACTIONS).
    ActionCount,
    /// An action range is not finite with `lo < hi`.
    ActionRange,
    /// A resolution is outside `1..=24` bits.
    Bits,
    /// A skew is not monotone, not finite, or its table does not span the range.
    Skew,
    /// A basis input's normalisation is not finite or has a zero scale.
    Normalisation,
    /// The basis does not match the inputs its controller feeds it.
    BasisShape,
    /// The RBF grid is empty, too large, or its width `sigma` is not positive and finite.
    RbfGrid,
    /// A polynomial basis has no terms, too many, or an exponent table of the wrong size.
    Monomial,
    /// A tree's node array is malformed: a child out of its tree, a split feature out of range.
    TreeIndex,
    /// The controller's parameters are invalid (zero actions, a factor `K <= 1`, ...).
    Controller,
    /// The number of weights is not what the basis and controller require.
    WeightCount,
    /// A weight, threshold, centre or other stored number is NaN or infinite.
    NonFinite,
    /// The policy needs more working space than this runtime has (too many inputs or blocks).
    Capacity,
    /// A state passed to `decide` has the wrong number of components.
    StateLength,
    /// A state passed to `decide` contains NaN or an infinity.
    NonFiniteState,
    /// The output buffer given to the blob writer is too small.
    BufferTooSmall,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Error::BadMagic => "not a BAS policy blob (bad magic)",
            Error::UnsupportedVersion => "policy blob format version not supported by this runtime",
            Error::Truncated => "policy blob is truncated",
            Error::Checksum => "policy blob checksum mismatch (corrupted bytes)",
            Error::Malformed => "policy blob fields do not decode",
            Error::TrailingBytes => "policy blob has unexpected bytes before its checksum",
            Error::DomainName => "policy blob domain name is empty or too long",
            Error::StateDim => "policy state dimension is zero or too large",
            Error::Discount => "policy discount factor is not in [0, 1]",
            Error::ActionCount => "policy must have between 1 and 4 action variables",
            Error::ActionRange => "action range must be finite with lo < hi",
            Error::Bits => "action resolution must be between 1 and 24 bits",
            Error::Skew => "action skew is not a finite monotone map onto the range",
            Error::Normalisation => "basis normalisation is not finite or has a zero scale",
            Error::BasisShape => "basis inputs do not match the controller",
            Error::RbfGrid => "RBF grid is empty or too large, or sigma is not positive",
            Error::Monomial => "polynomial basis terms are missing or malformed",
            Error::TreeIndex => "tree ensemble has a node index or feature out of range",
            Error::Controller => "controller parameters are invalid",
            Error::WeightCount => "number of weights does not match basis and controller",
            Error::NonFinite => "policy contains a NaN or infinite number",
            Error::Capacity => "policy exceeds the runtime's fixed capacity",
            Error::StateLength => "state has the wrong number of components",
            Error::NonFiniteState => "state contains NaN or an infinite value",
            Error::BufferTooSmall => "output buffer too small for the policy blob",
        };
        f.write_str(text)
    }
}

impl core::error::Error for Error {}

impl From<postcard::Error> for Error {
    fn from(e: postcard::Error) -> Self {
        match e {
            postcard::Error::DeserializeUnexpectedEnd => Error::Truncated,
            postcard::Error::SerializeBufferFull => Error::BufferTooSmall,
            _ => Error::Malformed,
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    extern crate std;
    use std::string::ToString;

    #[test]
    fn messages_are_one_line() {
        let all = [
            Error::BadMagic,
            Error::UnsupportedVersion,
            Error::Truncated,
            Error::Checksum,
            Error::Malformed,
            Error::TrailingBytes,
            Error::DomainName,
            Error::StateDim,
            Error::Discount,
            Error::ActionCount,
            Error::ActionRange,
            Error::Bits,
            Error::Skew,
            Error::Normalisation,
            Error::BasisShape,
            Error::RbfGrid,
            Error::Monomial,
            Error::TreeIndex,
            Error::Controller,
            Error::WeightCount,
            Error::NonFinite,
            Error::Capacity,
            Error::StateLength,
            Error::NonFiniteState,
            Error::BufferTooSmall,
        ];
        let mut seen = std::collections::HashSet::new();
        for e in all {
            let s = e.to_string();
            assert!(!s.is_empty() && !s.contains('\n'), "{e:?}");
            assert!(seen.insert(s), "duplicate message for {e:?}");
        }
    }
}
