//! SICK LMS2xx telegrams: the CRC against telegrams printed in the SICK LMS2xx telegram
//! listing, framing in a byte stream, measured-value replies, damaged telegrams.

mod common;

use syncscan_sensors::decode::sick::{crc16, encode, Framer, SickError, Telegram};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// Host-to-scanner telegrams as printed in the telegram listing (command, data, CRC).
const LISTING: &[(&str, u8, &str)] = &[
    // 0x30 0x01: request measured values (all values, continuous off).
    ("02 00 02 00 30 01 31 18", 0x30, "01"),
    // 0x20 0x40 / 0x41 / 0x48: change the baud rate to 38400 / 19200 / 9600.
    ("02 00 02 00 20 40 50 08", 0x20, "40"),
    ("02 00 02 00 20 41 51 08", 0x20, "41"),
    ("02 00 02 00 20 48 58 08", 0x20, "48"),
    // 0x31: status request.
    ("02 00 01 00 31 15 12", 0x31, ""),
    // 0x20 0x00 "SICK_LMS": enter installation mode with the default password.
    (
        "02 00 0a 00 20 00 53 49 43 4b 5f 4c 4d 53 be c5",
        0x20,
        "00 53 49 43 4b 5f 4c 4d 53",
    ),
];

fn check(telegram: &[u8], command: u8, data: &[u8]) {
    let n = telegram.len();
    assert_eq!(
        crc16(&telegram[..n - 2]).to_le_bytes(),
        [telegram[n - 2], telegram[n - 1]]
    );
    let t = Telegram::parse(telegram).unwrap();
    assert_eq!((t.address, t.command, t.data.as_slice()), (telegram[1], command, data));
    assert_eq!(encode(t.address, t.command, &t.data), telegram);
}

#[test]
fn crc_matches_the_telegram_listing() {
    for (t, cmd, data) in LISTING {
        check(&hex(t), *cmd, &hex(data));
    }
}

/// A measured-values reply (`0xB0`) in the listing's layout: count word (bits 14-15 unit),
/// values, status byte. Written to `testdata/sick/measured_values_cm.bin` by this test suite's
/// generator below and checked byte for byte.
fn reply(unit_bits: u16, values: &[u16]) -> Vec<u8> {
    let mut data = ((values.len() as u16) | (unit_bits << 14)).to_le_bytes().to_vec();
    for v in values {
        data.extend_from_slice(&v.to_le_bytes());
    }
    data.push(0x10); // status
    encode(0x80, 0xB0, &data)
}

#[test]
fn measured_values_reply_from_testdata() {
    let bytes = common::testdata("sick/measured_values_cm.bin");
    assert_eq!(bytes, reply(0, &[100, 250, 0x1fff, 0, 8183]));
    let scan = Telegram::parse(&bytes).unwrap().measured_values().unwrap();
    assert_eq!(scan.unit_mm, 10);
    assert_eq!(scan.ranges_mm, vec![1000, 2500, 81910, 0, 81830]);
    assert_eq!(scan.status, Some(0x10));
    let mm = Telegram::parse(&reply(1, &[1234, 0x2000 | 55]))
        .unwrap()
        .measured_values()
        .unwrap();
    assert_eq!(mm.ranges_mm, vec![1234, 55]);
    assert_eq!(mm.raw[1], 0x2000 | 55);
}

#[test]
fn framer_resynchronizes_after_noise_and_corruption() {
    let good = common::testdata("sick/measured_values_cm.bin");
    let mut corrupt = good.clone();
    corrupt[7] ^= 0x01;
    let mut stream = vec![0x00, 0x55, 0x02]; // noise, including a stray STX
    stream.extend_from_slice(&corrupt);
    stream.extend_from_slice(&good);
    stream.extend_from_slice(&hex(LISTING[0].0));
    let mut f = Framer::new();
    let mut ok = Vec::new();
    let mut errors = Vec::new();
    // Feed in small pieces: telegrams split across reads must still be found.
    for chunk in stream.chunks(5) {
        for r in f.push(chunk) {
            match r {
                Ok(t) => ok.push(t),
                Err(e) => errors.push(e),
            }
        }
    }
    assert_eq!(ok.len(), 2, "errors: {errors:?}");
    assert_eq!(ok[0].command, 0xB0);
    assert_eq!(ok[1].command, 0x30);
    assert!(errors.iter().any(|e| matches!(e, SickError::Crc { .. })), "{errors:?}");
    assert_eq!(f.pending(), 0);
}

#[test]
fn truncated_and_flipped_telegrams_give_typed_errors() {
    let good = common::testdata("sick/measured_values_cm.bin");
    for len in 0..good.len() {
        let e = Telegram::parse(&good[..len]).unwrap_err();
        assert!(
            matches!(e, SickError::Truncated { .. } | SickError::BadLength(_)),
            "{len}: {e}"
        );
    }
    for i in 0..good.len() {
        for mask in [0x01u8, 0x80] {
            let mut b = good.clone();
            b[i] ^= mask;
            // A single flipped bit never passes the CRC.
            assert!(Telegram::parse(&b).is_err(), "byte {i} mask {mask:#x}");
        }
    }
    let bad_count = encode(0x80, 0xB0, &[0x05, 0x00, 0x01]);
    assert!(matches!(
        Telegram::parse(&bad_count).unwrap().measured_values(),
        Err(SickError::BadValueCount { count: 5, .. })
    ));
}
