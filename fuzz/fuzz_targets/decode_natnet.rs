//! Fuzzes the NatNet decoder: any bytes, with the 3.0 and 4.1 frame layouts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::natnet::{decode_packet, Version};

fuzz_target!(|data: &[u8]| {
    let _ = decode_packet(data, Version::V3);
    let _ = decode_packet(data, Version([4, 1, 0, 0]));
});
