//! Fuzzes the Ouster packet decoder and scan batcher with the legacy and dual-return layouts.
//! Inputs are split into packets of the profile's size, so the pixel decoding is reached.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::ouster::{OusterMeta, ScanBatcher};

fn metas() -> &'static [OusterMeta; 2] {
    static M: OnceLock<[OusterMeta; 2]> = OnceLock::new();
    M.get_or_init(|| {
        let legacy = include_str!("../../tests/data/lidar/OS-1-32-G_v2.1.1_1024x10.json");
        let dual = include_str!("../../tests/data/lidar/OS-0-32-U1_v2.2.0_1024x10.json");
        [OusterMeta::from_json(legacy).unwrap(), OusterMeta::from_json(dual).unwrap()]
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else { return };
    let meta = &metas()[usize::from(sel & 1)];
    let mut b = ScanBatcher::new(meta.clone());
    for chunk in rest.chunks(meta.packet_size()) {
        let _ = b.push(chunk, None);
    }
    if let Some(s) = b.finish() {
        let _ = s.range_image();
        assert!(s.columns_received <= s.columns * s.packets.max(1));
    }
    // Arbitrary metadata JSON must not panic either.
    if let Ok(text) = std::str::from_utf8(rest) {
        let _ = OusterMeta::from_json(text);
    }
});
