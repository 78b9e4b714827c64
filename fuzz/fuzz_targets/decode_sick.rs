//! Fuzzes SICK LMS2xx telegram parsing and the stream framer (fed in two pieces).
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::sick::{Framer, Telegram};

fuzz_target!(|data: &[u8]| {
    if let Ok(t) = Telegram::parse(data) {
        let _ = t.measured_values();
    }
    let mut f = Framer::new();
    let mid = data.len() / 2;
    let mut n = f.push(&data[..mid]).len();
    n += f.push(&data[mid..]).len();
    assert!(n <= data.len());
});
