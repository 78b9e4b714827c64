//! Fuzzes the Velodyne decoder: data packets (any model, forced or from the product byte),
//! position packets and their NMEA, the scan batcher, and the driver-side return geometry.
#![no_main]

use libfuzzer_sys::fuzz_target;
use syncscan_sensors::decode::velodyne::{
    parse_nmea, DataPacket, DecoderConfig, Geometry, Model, PositionPacket, VelodyneDecoder, PACKET_SIZE,
    POSITION_PACKET_SIZE,
};

fuzz_target!(|data: &[u8]| {
    let Some((&sel, rest)) = data.split_first() else { return };
    let model = match sel % 6 {
        0 => None,
        k => Some(Model::ALL[usize::from(k - 1)]),
    };
    let cut = (sel & 0x80 != 0).then_some(f64::from(sel) * 1.5);
    let mut d = VelodyneDecoder::new(DecoderConfig { model, cut_angle_deg: cut });
    let mut out = Vec::new();
    // The input as one datagram, then cut into data- and position-packet sized datagrams.
    let _ = d.push(rest, Some(0), &mut out);
    let mut t = 0;
    let mut at = 0;
    while at < rest.len() {
        let n = if rest[at] & 1 == 0 { PACKET_SIZE } else { POSITION_PACKET_SIZE };
        let chunk = &rest[at..(at + n).min(rest.len())];
        t += 1_000_000;
        let _ = d.push(chunk, Some(t), &mut out);
        let _ = PositionPacket::parse(chunk, None);
        if let Ok(p) = DataPacket::parse(chunk) {
            for m in Model::ALL {
                let g = Geometry::new(m);
                p.for_each_return(&g, |r| {
                    let _ = g.xyz(&r);
                });
            }
        }
        at += n;
    }
    d.finish(&mut out);
    let _ = parse_nmea(rest.get(..rest.len().min(128)).unwrap_or(rest));
});
