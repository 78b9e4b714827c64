//! The attachment rmw_zenoh puts on every published sample (design document, "Publishers"):
//! 8 bytes sequence number (`int64`, little endian), 8 bytes source timestamp (ns since the Unix
//! epoch, `int64`, little endian), 1 byte the GID's length (16), 16 bytes the publisher's GID.
//! That is the Zenoh serialization (zenoh-ext) of `(i64, i64, [u8; 16])`: the array's length is
//! a LEB128 varint, one byte for 16.

/// The encoded size.
pub const ATTACHMENT_LEN: usize = 33;

/// The three fields of an attachment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's sequence number of this message (from 1).
    pub sequence_number: i64,
    /// When it was published, ns since the Unix epoch.
    pub source_timestamp: i64,
    /// The publisher's GID.
    pub source_gid: [u8; 16],
}

/// Why an attachment could not be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AttachmentError {
    /// Shorter than the fixed fields.
    #[error(
        "attachment of {0} bytes, at least {ATTACHMENT_LEN} expected (seq i64, timestamp i64, GID length, 16-byte GID)"
    )]
    Short(usize),
    /// The GID length is not 16.
    #[error("attachment GID length byte is {0}, 16 expected")]
    GidLength(u8),
}

impl Attachment {
    /// The 33 bytes.
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut b = [0u8; ATTACHMENT_LEN];
        b[..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        b[8..16].copy_from_slice(&self.source_timestamp.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.source_gid);
        b
    }

    /// Reads an attachment (bytes after the GID are ignored: later rmw versions may add fields).
    pub fn decode(b: &[u8]) -> Result<Attachment, AttachmentError> {
        if b.len() < ATTACHMENT_LEN {
            return Err(AttachmentError::Short(b.len()));
        }
        if b[16] != 16 {
            return Err(AttachmentError::GidLength(b[16]));
        }
        let i64_at = |o: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b[o..o + 8]);
            i64::from_le_bytes(a)
        };
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&b[17..33]);
        Ok(Attachment {
            sequence_number: i64_at(0),
            source_timestamp: i64_at(8),
            source_gid: gid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_zenoh_ext_serialization() {
        let a = Attachment {
            sequence_number: 7,
            source_timestamp: 0x0102_0304_0506_0708,
            source_gid: core::array::from_fn(|i| i as u8 + 0xa0),
        };
        let mut s = zenoh_ext::ZSerializer::new();
        s.serialize(a.sequence_number);
        s.serialize(a.source_timestamp);
        s.serialize(a.source_gid);
        let z = s.finish().to_bytes().to_vec();
        assert_eq!(z.as_slice(), a.encode().as_slice());
        assert_eq!(Attachment::decode(&z).unwrap(), a);
    }

    #[test]
    fn bad_attachments_are_errors() {
        assert_eq!(Attachment::decode(&[0; 32]), Err(AttachmentError::Short(32)));
        let mut b = [0u8; 33];
        b[16] = 15;
        assert_eq!(Attachment::decode(&b), Err(AttachmentError::GidLength(15)));
        b[16] = 16;
        let mut long = b.to_vec();
        long.push(9);
        assert!(Attachment::decode(&long).is_ok());
    }
}
