//! Fuzzes the ROS 1 bag record parser: the records of a (decompressed) chunk, their header
//! fields, chunk decompression with every compression name, and the messages they hold decoded
//! as every supported type.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_rosbag::ros1::{decompress_chunk, parse_records};
use syncscan_rosmsg::{AnyMessage, Encoding, SUPPORTED_TYPES};

fuzz_target!(|data: &[u8]| {
    for r in parse_records(data).take(1000) {
        let Ok(r) = r else { break };
        let _ = (r.fields.op(), r.fields.u32("conn"), r.fields.time("time"), r.fields.string("topic"));
        assert!(r.data_offset + r.data.len() <= data.len());
        if let Some(t) = SUPPORTED_TYPES.get(r.data.len() % SUPPORTED_TYPES.len()) {
            let _ = AnyMessage::decode(t, r.data, Encoding::Ros1);
        }
    }
    for c in ["none", "bz2", "lz4", "zip"] {
        let _ = decompress_chunk(c, data, data.len().saturating_mul(3) % (1 << 20));
    }
});
