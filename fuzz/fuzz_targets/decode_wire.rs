//! Fuzzes `syncscan_core::wire::decode` with arbitrary bytes (copied into an aligned buffer, as
//! Multi-Buffer slots are) and, when it decodes, checks that re-encoding gives a message that
//! decodes to the same header.
//!
//! The first input byte chooses a mode: when it is odd, the header checksum of the rest is
//! fixed up before decoding, so the fuzzer gets past the CRC and explores the payload parsers.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_core::wire::{decode, encode_to_buf, AlignedBuf, HEADER_LEN};

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let mut buf = AlignedBuf::from_bytes(rest);
    if mode & 1 == 1 && rest.len() >= HEADER_LEN {
        let crc = crc32fast::hash(&buf.as_slice()[..44]);
        buf.as_mut_slice()[44..48].copy_from_slice(&crc.to_le_bytes());
    }
    if let Ok((header, msg)) = decode(buf.as_slice()) {
        let again = encode_to_buf(&msg, &header.meta).expect("a decoded message re-encodes");
        let (h2, _) = decode(again.as_slice()).expect("a re-encoded message decodes");
        assert_eq!(h2.meta, header.meta);
        assert_eq!(h2.msg_type, header.msg_type);
    }
});
