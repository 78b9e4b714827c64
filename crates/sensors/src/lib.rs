//! syncscan-sensors: the sensor layer: the protocol bridge's drivers.
//!
//! # Overview
//! - [`decode`]: real device protocol decoders: OptiTrack NatNet ([`decode::natnet`]),
//!   Ouster lidar ([`decode::ouster`]), Velodyne VLP-16, VLP-32C, HDL-32E ([`decode::velodyne`]), ART DTrack ASCII
//!   ([`decode::dtrack`]) and SICK LMS2xx telegrams ([`decode::sick`]). Each is a
//!   [`decode::DatagramDecoder`], fed from a capture ([`decode::capture::read_capture`]) or a
//!   live socket ([`decode::udp::UdpSource`]). Decoders report device times and the capture
//!   time; global stamps come from the sync layer.
//! - [`bridge`]: the protocol bridge, its [`bridge::Driver`] trait and the drivers, real and
//!   simulated; [`sim`]: the simulated devices' physics and timing; [`reading`]: the timing
//!   facts of a reading, below both (the simulation does not depend on the bridge). Drivers
//!   wait on the one global clock, [`syncscan_core::Clock`].
//!
//! # Example
//! ```
//! use syncscan_sensors::decode::natnet::{Message, NatNetDecoder};
//!
//! // A NatNet echo request: message id 12, 8 payload bytes (the client's timestamp).
//! let mut packet = vec![12, 0, 8, 0];
//! packet.extend_from_slice(&278554190u64.to_le_bytes());
//! let msg = NatNetDecoder::default().decode(&packet)?;
//! assert_eq!(msg, Message::EchoRequest { timestamp: 278554190 });
//!
//! // A truncated packet is a typed error, never a panic.
//! assert!(NatNetDecoder::default().decode(&packet[..6]).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! `examples/decode_pcap.rs` decodes an Ouster capture into range images and 3D points.
#![deny(missing_docs)]

pub mod bridge;
pub mod decode;
pub mod reading;
pub mod ros;
pub mod sim;
