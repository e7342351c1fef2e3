//! What [`Policy::new_checked`] validates: the header, the checksum, and every field,
//! so that no accessor and no decision can later panic, read out of bounds or loop.

use super::format::{crc32, decode};
use super::{required_version, Body, Policy, FORMAT_VERSION, MAGIC, MIN_FORMAT_VERSION};
use crate::basis::MAX_INPUTS;
use crate::le::F32s;
use crate::{LoadError, MAX_BLOCKS, MAX_DOMAIN_LEN, MAX_STATE_DIM};

impl<'a> Policy<'a> {
    /// Decodes and validates a blob; on success nothing about the policy can fail later.
    ///
    /// ```
    /// # use bas_runtime::{LoadError, Policy};
    /// assert_eq!(Policy::new_checked(b"not a policy").unwrap_err(), LoadError::BadMagic);
    /// ```
    pub fn new_checked(bytes: &'a [u8]) -> Result<Self, LoadError> {
        if bytes.get(..4) != Some(&MAGIC[..]) {
            return Err(if MAGIC.starts_with(bytes) {
                LoadError::Truncated
            } else {
                LoadError::BadMagic
            });
        }
        // The version is read before the checksum so that a blob from a newer writer
        // says so instead of "corrupted".
        let (head, _) = decode::<([u8; 4], u16)>(bytes)?;
        if !(MIN_FORMAT_VERSION..=FORMAT_VERSION).contains(&head.1) {
            return Err(LoadError::UnsupportedVersion);
        }
        let split = bytes.len().checked_sub(4).ok_or(LoadError::Truncated)?;
        let (content, trailer) = bytes.split_at_checked(split).ok_or(LoadError::Truncated)?;
        let stored = match trailer {
            &[a, b, c, d] => u32::from_le_bytes([a, b, c, d]),
            _ => return Err(LoadError::Truncated),
        };
        if crc32(content) != stored {
            return Err(LoadError::Checksum);
        }
        let (body, rest) = decode::<Body<'a>>(content)?;
        if !rest.is_empty() {
            return Err(LoadError::TrailingBytes);
        }
        Self::from_body(body)
    }

    pub(crate) fn from_body(body: Body<'a>) -> Result<Self, LoadError> {
        if body.magic != MAGIC {
            return Err(LoadError::BadMagic);
        }
        // Exactly the version the basis and the controller need: one encoding per policy.
        if body.version != required_version(&body.basis, &body.controller) {
            return Err(LoadError::UnsupportedVersion);
        }
        if body.domain.is_empty() || body.domain.len() > MAX_DOMAIN_LEN {
            return Err(LoadError::DomainName);
        }
        let state_dim = body.state_dim as usize;
        if state_dim == 0 || state_dim > MAX_STATE_DIM {
            return Err(LoadError::StateDim);
        }
        if !(body.discount >= 0.0 && body.discount <= 1.0) {
            return Err(LoadError::Discount);
        }
        let actions = body.actions.as_slice();
        if actions.is_empty() {
            return Err(LoadError::ActionCount);
        }
        for a in actions {
            a.check()?;
        }
        let blocks = body.controller.blocks(actions);
        if blocks == 0 || blocks > MAX_BLOCKS {
            return Err(LoadError::Capacity);
        }
        body.controller.check(actions)?;
        let inputs = body.controller.inputs(state_dim, actions.len());
        if inputs > MAX_INPUTS {
            return Err(LoadError::Capacity);
        }
        if body.basis.inputs() != inputs {
            return Err(LoadError::BasisShape);
        }
        let norm = F32s::new_checked(body.normalise.as_bytes()).map_err(|e| match e {
            LoadError::NonFinite => LoadError::Normalisation,
            e => e,
        })?;
        if norm.len() != 2 * inputs || (0..inputs).any(|i| norm.get(2 * i + 1) == 0.0) {
            return Err(LoadError::Normalisation);
        }
        let group = body.controller.query_blocks(actions);
        let tree_depths = body.basis.check(blocks, group)?;
        let weights = F32s::new_checked(body.weights.as_bytes())?;
        let expected = blocks
            .checked_mul(body.basis.features())
            .ok_or(LoadError::Capacity)?;
        if weights.len() != expected {
            return Err(LoadError::WeightCount);
        }
        Ok(Policy {
            body,
            inputs,
            blocks,
            tree_depths,
        })
    }
}
