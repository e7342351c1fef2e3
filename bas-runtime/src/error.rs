//! The runtime's errors, one type per operation: [`LoadError`] for checking a blob
//! (`Policy::new_checked`, and the writer, which refuses what the loader would) and
//! [`DecideError`] for `Controller::decide`, and [`CalibrationError`] for restoring a
//! controller's calibration (`Controller::set_query_costs`).
//!
//! Both are unit-variant enums, like postcard's: `Copy`, one byte, no allocation, and a
//! [`Display`](fmt::Display) text of one line that names the problem for a person.

use core::fmt;

/// Why a policy blob does not load.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum LoadError {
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
    /// The state dimension is zero or above [`MAX_STATE_DIM`](crate::MAX_STATE_DIM).
    StateDim,
    /// The discount factor is not a number in `[0, 1]`.
    Discount,
    /// There are no action variables, or more than
    /// [`MAX_ACTION_VARS`](crate::MAX_ACTION_VARS).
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
    /// The blob is well formed but needs a controller, basis or skew that this build of
    /// the runtime left out (its Cargo feature is off).
    Unsupported,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LoadError::BadMagic => "not a BAS policy blob (bad magic)",
            LoadError::UnsupportedVersion => {
                "policy blob format version not supported by this runtime"
            }
            LoadError::Truncated => "policy blob is truncated",
            LoadError::Checksum => "policy blob checksum mismatch (corrupted bytes)",
            LoadError::Malformed => "policy blob fields do not decode",
            LoadError::TrailingBytes => "policy blob has unexpected bytes before its checksum",
            LoadError::DomainName => "policy blob domain name is empty or too long",
            LoadError::StateDim => "policy state dimension is zero or too large",
            LoadError::Discount => "policy discount factor is not in [0, 1]",
            LoadError::ActionCount => "policy must have between 1 and 4 action variables",
            LoadError::ActionRange => "action range must be finite with lo < hi",
            LoadError::Bits => "action resolution must be between 1 and 24 bits",
            LoadError::Skew => "action skew is not a finite monotone map onto the range",
            LoadError::Normalisation => "basis normalisation is not finite or has a zero scale",
            LoadError::BasisShape => "basis inputs do not match the controller",
            LoadError::RbfGrid => "RBF grid is empty or too large, or sigma is not positive",
            LoadError::Monomial => "polynomial basis terms are missing or malformed",
            LoadError::TreeIndex => "tree ensemble has a node index or feature out of range",
            LoadError::Controller => "controller parameters are invalid",
            LoadError::WeightCount => "number of weights does not match basis and controller",
            LoadError::NonFinite => "policy contains a NaN or infinite number",
            LoadError::Capacity => "policy exceeds the runtime's fixed capacity",
            LoadError::Unsupported => {
                "policy needs a controller, basis or skew this runtime was built without"
            }
        })
    }
}

impl core::error::Error for LoadError {}

impl From<postcard::Error> for LoadError {
    fn from(e: postcard::Error) -> Self {
        match e {
            postcard::Error::DeserializeUnexpectedEnd => LoadError::Truncated,
            _ => LoadError::Malformed,
        }
    }
}

/// Why `Controller::decide` refused a state (the caller then actuates
/// `Policy::safe_action`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum DecideError {
    /// The state has the wrong number of components.
    StateLength,
    /// The state contains NaN or an infinity.
    NonFiniteState,
}

impl fmt::Display for DecideError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DecideError::StateLength => "state has the wrong number of components",
            DecideError::NonFiniteState => "state contains NaN or an infinite value",
        })
    }
}

impl core::error::Error for DecideError {}

/// Why `Controller::set_query_costs` refused a saved calibration (the controller keeps
/// what it had).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CalibrationError {
    /// The query costs cannot be measurements: `min` above `max`, or one of them 0
    /// without the other.
    Inconsistent,
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CalibrationError::Inconsistent => {
                "calibration query costs are inconsistent (min above max, or one of them 0)"
            }
        })
    }
}

impl core::error::Error for CalibrationError {}

#[cfg(test)]
mod test {
    use super::*;
    extern crate std;
    use std::string::{String, ToString};

    /// Every variant, in declaration order (bas-capi's tables follow the same order).
    const LOAD: [LoadError; 23] = [
        LoadError::BadMagic,
        LoadError::UnsupportedVersion,
        LoadError::Truncated,
        LoadError::Checksum,
        LoadError::Malformed,
        LoadError::TrailingBytes,
        LoadError::DomainName,
        LoadError::StateDim,
        LoadError::Discount,
        LoadError::ActionCount,
        LoadError::ActionRange,
        LoadError::Bits,
        LoadError::Skew,
        LoadError::Normalisation,
        LoadError::BasisShape,
        LoadError::RbfGrid,
        LoadError::Monomial,
        LoadError::TreeIndex,
        LoadError::Controller,
        LoadError::WeightCount,
        LoadError::NonFinite,
        LoadError::Capacity,
        LoadError::Unsupported,
    ];

    #[test]
    fn messages_are_one_line_and_distinct() {
        let decide = [DecideError::StateLength, DecideError::NonFiniteState];
        let texts: std::vec::Vec<String> = LOAD
            .iter()
            .map(ToString::to_string)
            .chain(decide.iter().map(ToString::to_string))
            .collect();
        let mut seen = std::collections::HashSet::new();
        for s in texts {
            assert!(!s.is_empty() && !s.contains('\n'), "{s}");
            assert!(seen.insert(s.clone()), "duplicate message {s}");
        }
    }
}
