//! Fuzzes `syncscan_core::wire::decode` with arbitrary bytes (copied into an aligned buffer, as
//! Multi-Buffer slots are) and, when it decodes, checks that re-encoding gives a message that
//! decodes to the same header.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_core::wire::{decode, encode_to_buf, AlignedBuf};

fuzz_target!(|data: &[u8]| {
    let buf = AlignedBuf::from_bytes(data);
    if let Ok((header, msg)) = decode(buf.as_slice()) {
        let again = encode_to_buf(&msg, &header.meta).expect("a decoded message re-encodes");
        let (h2, _) = decode(again.as_slice()).expect("a re-encoded message decodes");
        assert_eq!(h2.meta, header.meta);
        assert_eq!(h2.msg_type, header.msg_type);
    }
});
