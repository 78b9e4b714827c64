//! Fuzzes the pcap / pcapng reader (pcap-file plus etherparse) on arbitrary bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::capture::read_capture;

fuzz_target!(|data: &[u8]| {
    let _ = read_capture(data);
});
