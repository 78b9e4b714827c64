//! A live UDP source: datagrams from a bound socket, fed to any [`DatagramDecoder`].
//!
//! The bind address is configurable (`0.0.0.0:7502` for an Ouster, `0.0.0.0:1511` plus
//! [`UdpSource::join_multicast_v4`] for NatNet, `127.0.0.1:0` in tests). Each datagram carries
//! its host arrival time (`CLOCK_REALTIME`, ns) in `capture_time_ns`, like a pcap record; it is
//! an arrival time, not an acquisition stamp.

use std::io;
use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use thiserror::Error;

use super::capture::Datagram;
use super::DatagramDecoder;

/// Largest datagram received (larger ones are truncated by the OS and rejected by decoders).
pub const MAX_DATAGRAM: usize = 65_536;

/// Receiving or decoding one datagram failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum DriveError<E: std::error::Error + 'static> {
    /// The socket failed (including a read timeout: `WouldBlock` / `TimedOut`).
    #[error("UDP receive failed: {0}")]
    Io(#[from] io::Error),
    /// The datagram was received but rejected by the decoder; the source stays usable.
    #[error("datagram from {from} rejected: {source}")]
    Decode {
        /// Sender.
        from: SocketAddr,
        /// The decoder's error.
        #[source]
        source: E,
    },
}

/// A bound UDP socket producing [`Datagram`]s.
#[derive(Debug)]
pub struct UdpSource {
    socket: UdpSocket,
    buf: Vec<u8>,
}

impl UdpSource {
    /// Binds to `addr`.
    pub fn bind(addr: impl ToSocketAddrs) -> io::Result<UdpSource> {
        Ok(UdpSource {
            socket: UdpSocket::bind(addr)?,
            buf: vec![0; MAX_DATAGRAM],
        })
    }

    /// Joins an IPv4 multicast group (NatNet's default is 239.255.42.99) on `interface`
    /// (`0.0.0.0` for the default interface).
    pub fn join_multicast_v4(&self, group: Ipv4Addr, interface: Ipv4Addr) -> io::Result<()> {
        self.socket.join_multicast_v4(&group, &interface)
    }

    /// The bound address (useful after binding port 0).
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Sets a read timeout; `None` blocks forever.
    pub fn set_read_timeout(&self, timeout: Option<Duration>) -> io::Result<()> {
        self.socket.set_read_timeout(timeout)
    }

    /// The underlying socket (for options this type does not wrap).
    pub fn socket(&self) -> &UdpSocket {
        &self.socket
    }

    /// Receives one datagram.
    pub fn recv(&mut self) -> io::Result<Datagram> {
        let (n, from) = self.socket.recv_from(&mut self.buf)?;
        let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
        Ok(Datagram {
            capture_time_ns: Some(i64::try_from(now.as_nanos()).unwrap_or(i64::MAX)),
            src: Some(from),
            dst: self.socket.local_addr().ok(),
            payload: self.buf[..n].to_vec(),
        })
    }

    /// Receives one datagram and feeds it to `decoder`, appending its outputs to `out`.
    pub fn drive<D: DatagramDecoder>(
        &mut self,
        decoder: &mut D,
        out: &mut Vec<D::Output>,
    ) -> Result<(), DriveError<D::Error>> {
        let d = self.recv()?;
        let from = d.src.expect("recv sets the sender");
        // A live socket receives only what was sent to its port: the port filter of capture
        // replay does not apply.
        let d = Datagram { dst: None, ..d };
        decoder
            .decode(&d, out)
            .map_err(|source| DriveError::Decode { from, source })
    }
}
