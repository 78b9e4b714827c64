//! Real device protocol decoders, usable from captures and as live UDP drivers.
//!
//! # Overview
//! - [`natnet`]: OptiTrack NatNet 3+ ([`natnet::NatNetDecoder`]): frames of data with rigid
//!   bodies and the server's exposure/receive/transmit times, server info, model definitions.
//! - [`ouster`]: Ouster lidar packets, legacy and RNG19/RNG15 profiles
//!   ([`ouster::ScanBatcher`] into [`ouster::Scan`]s; [`ouster::OusterMeta::ray_table`] is the
//!   `RayTable` model from the beam intrinsics).
//! - [`velodyne`]: the Velodyne family (VLP-16, Puck LITE / Hi-Res, VLP-32C, HDL-32E): data
//!   packets into per-scan point summaries ([`velodyne::VelodyneDecoder`]) and per-return
//!   geometry ([`velodyne::DataPacket::for_each_return`], [`velodyne::Geometry`]); position
//!   packets (GPS time, PPS status, NMEA fix).
//! - [`dtrack`]: ART DTrack2/3 ASCII frames (`fr`, `ts`, `6dcal`, `6d`) into 6DOF bodies.
//! - [`sick`]: SICK LMS2xx telegrams: framing, CRC, measured-value replies.
//! - [`sick_cola`]: SICK CoLa-A / CoLa-B telegrams (LMS1xx, LMS5xx, TiM, LMS4000, MRS) in a TCP
//!   byte stream, and their `LMDscandata` scans with every channel and block.
//! - [`capture`]: UDP datagrams (and reassembled TCP streams) out of pcap/pcapng files; [`udp::UdpSource`]: the same
//!   [`capture::Datagram`]s from a socket. Both feed any [`DatagramDecoder`].
//!
//! # Contracts
//! - A decoder never panics: every input either decodes or gives a typed error naming what
//!   is wrong (a field and offset, a count, a CRC), and a bad packet never poisons the state
//!   used for the next one. Data that is merely incomplete (a scan with missing columns, a
//!   DTrack record type that is not modelled) is not an error: it is counted in the output.
//! - Decoders report *device* times (sensor timestamps, server clock ticks) and, from
//!   captures, the capture time; turning them into global `Stamp`s is the sync layer's job,
//!   so conversions to `PoseSample` take the stamp as an argument.
//! - Decoders do no I/O; only [`capture::read_capture`] (on bytes) and [`udp`] touch data
//!   from outside.

pub mod bytes;
pub mod capture;
pub mod dtrack;
pub mod natnet;
pub mod ouster;
pub mod sick;
pub mod sick_cola;
pub mod udp;
pub mod velodyne;

use capture::Datagram;

/// A decoder fed one datagram at a time, by a capture replay or a live [`udp::UdpSource`]:
/// the shape in which the protocol bridge drives every real device.
pub trait DatagramDecoder {
    /// What the decoder produces (a message, a frame, a scan).
    type Output;
    /// Why a datagram was rejected.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Decodes one datagram, appending what it completed to `out` (possibly nothing: a scan
    /// completes on a later packet). On error, the datagram is dropped and the decoder stays
    /// ready for the next one; outputs completed before the error are still appended.
    fn decode(&mut self, datagram: &Datagram, out: &mut Vec<Self::Output>) -> Result<(), Self::Error>;

    /// Flushes what is still in progress at the end of a stream.
    fn finish(&mut self, out: &mut Vec<Self::Output>) {
        let _ = out;
    }
}

impl DatagramDecoder for natnet::NatNetDecoder {
    type Output = natnet::Message;
    type Error = natnet::NatNetError;

    fn decode(&mut self, d: &Datagram, out: &mut Vec<natnet::Message>) -> Result<(), Self::Error> {
        out.push(natnet::NatNetDecoder::decode(self, &d.payload)?);
        Ok(())
    }
}

impl DatagramDecoder for ouster::ScanBatcher {
    type Output = ouster::Scan;
    type Error = ouster::OusterError;

    /// Datagrams to a port other than the metadata's lidar port (IMU packets) are ignored.
    fn decode(&mut self, d: &Datagram, out: &mut Vec<ouster::Scan>) -> Result<(), Self::Error> {
        if d.dst_port().is_some_and(|p| p != self.meta().udp_port_lidar) {
            return Ok(());
        }
        out.extend(self.push(&d.payload, d.capture_time_ns)?);
        Ok(())
    }

    fn finish(&mut self, out: &mut Vec<ouster::Scan>) {
        out.extend(ouster::ScanBatcher::finish(self));
    }
}

impl DatagramDecoder for velodyne::VelodyneDecoder {
    type Output = velodyne::Event;
    type Error = velodyne::VelodyneError;

    /// Data packets (at least 1206 bytes) and position packets (512 bytes), whatever the port.
    fn decode(&mut self, d: &Datagram, out: &mut Vec<velodyne::Event>) -> Result<(), Self::Error> {
        self.push(&d.payload, d.capture_time_ns, out)
    }

    fn finish(&mut self, out: &mut Vec<velodyne::Event>) {
        velodyne::VelodyneDecoder::finish(self, out);
    }
}

/// Decodes each datagram as one DTrack frame.
#[derive(Debug, Default)]
pub struct DtrackDecoder;

impl DatagramDecoder for DtrackDecoder {
    type Output = dtrack::Frame;
    type Error = dtrack::DtrackError;

    fn decode(&mut self, d: &Datagram, out: &mut Vec<dtrack::Frame>) -> Result<(), Self::Error> {
        out.push(dtrack::decode_frame(&d.payload)?);
        Ok(())
    }
}

/// Finds SICK telegrams in datagrams carrying the scanner's serial stream (a serial-to-UDP
/// bridge); telegrams may span datagrams.
#[derive(Debug, Default)]
pub struct SickDecoder {
    framer: sick::Framer,
}

impl DatagramDecoder for SickDecoder {
    type Output = sick::Telegram;
    type Error = sick::SickError;

    /// Returns the first framing error of the datagram, after appending every good telegram.
    fn decode(&mut self, d: &Datagram, out: &mut Vec<sick::Telegram>) -> Result<(), Self::Error> {
        let mut first_err = None;
        for r in self.framer.push(&d.payload) {
            match r {
                Ok(t) => out.push(t),
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        first_err.map_or(Ok(()), Err)
    }
}
