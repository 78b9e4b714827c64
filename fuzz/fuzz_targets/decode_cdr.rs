//! Fuzzes the CDR and ROS 1 message decoders: the input decoded as every supported type, both
//! as CDR (with its encapsulation header) and as ROS 1 serialization.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_rosmsg::{AnyMessage, Encoding, SUPPORTED_TYPES};

fuzz_target!(|data: &[u8]| {
    for t in SUPPORTED_TYPES {
        if let Ok(Some(m)) = AnyMessage::decode(t, data, Encoding::Cdr) {
            assert_eq!(m.type_name(), *t);
        }
        let _ = AnyMessage::decode(t, data, Encoding::Ros1);
    }
});
