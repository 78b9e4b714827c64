//! Fuzzes the DTrack ASCII decoder, including pose conversion of what it accepts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_core::Stamp;
use syncscan_sensors::decode::dtrack::decode_frame;

fuzz_target!(|data: &[u8]| {
    if let Ok(f) = decode_frame(data) {
        for b in &f.bodies {
            let _ = b.to_pose_sample(Stamp(0));
        }
    }
});
