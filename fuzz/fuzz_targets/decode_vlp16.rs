//! Fuzzes the VLP-16 packet decoder and scan builder.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::vlp16::Scan;

fuzz_target!(|data: &[u8]| {
    let mut s = Scan::new();
    let _ = s.push(data, None);
    let _ = s.range_model();
    let _ = s.range_image();
});
