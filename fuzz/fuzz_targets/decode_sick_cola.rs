//! Fuzzes the SICK CoLa-A / CoLa-B framer and LMDscandata decoder: the input as one byte
//! stream fed in two pieces, and as the arguments of a CoLa-B and a CoLa-A scan telegram.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::sick_cola::{frame, ColaDecoder, Encoding};

fn drain(d: &mut ColaDecoder, limit: usize) {
    let mut n = 0;
    while let Some(_r) = d.next_event() {
        n += 1;
        assert!(n <= limit, "more events than input bytes");
    }
}

fuzz_target!(|data: &[u8]| {
    let mut d = ColaDecoder::new();
    let mid = data.len() / 2;
    d.push(&data[..mid]);
    drain(&mut d, data.len());
    d.push(&data[mid..]);
    drain(&mut d, data.len());
    d.end_of_stream();
    drain(&mut d, data.len());
    for encoding in [Encoding::ColaB, Encoding::ColaA] {
        let mut payload = b"sSN LMDscandata ".to_vec();
        payload.extend_from_slice(data);
        let mut d = ColaDecoder::new();
        d.push(&frame(encoding, &payload));
        d.end_of_stream();
        drain(&mut d, payload.len() + 9);
    }
});
