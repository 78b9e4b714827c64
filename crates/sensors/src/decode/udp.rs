//! A live UDP source: datagrams from a bound socket, fed to any [`DatagramDecoder`].
//!
//! The bind address is configurable (`0.0.0.0:7502` for an Ouster, `0.0.0.0:1511` plus
//! [`UdpSource::join_multicast_v4`] for NatNet, `127.0.0.1:0` in tests). Each datagram carries
//! its host arrival time (`CLOCK_REALTIME`, ns) in `capture_time_ns`, like a pcap record; it is
//! an arrival time, not an acquisition stamp: the kernel's receive timestamp where the socket
//! gives one ([`enable_kernel_timestamps`], [`recv_stamped`]), so that a process that reads
//! late (a loaded machine) still knows when each datagram arrived.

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
        let socket = UdpSocket::bind(addr)?;
        // Best effort: without it, datagrams are stamped when read.
        let _ = enable_kernel_timestamps(&socket);
        Ok(UdpSource {
            socket,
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

    /// Receives one datagram, stamped with its kernel receive time where the socket gives one
    /// (see [`enable_kernel_timestamps`]; [`UdpSource::bind`] asks for it), else the time of
    /// this call.
    pub fn recv(&mut self) -> io::Result<Datagram> {
        let (n, from, age) = recv_stamped(&self.socket, &mut self.buf)?;
        let now = SystemTime::now().duration_since(UNIX_EPOCH).unwrap_or_default();
        let now = i64::try_from(now.as_nanos()).unwrap_or(i64::MAX);
        Ok(Datagram {
            capture_time_ns: Some(now.saturating_sub(age.unwrap_or(0))),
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

/// Asks the kernel to stamp every datagram `socket` receives with its receive time
/// (`SO_TIMESTAMPNS`), which [`recv_stamped`] returns.
pub fn enable_kernel_timestamps(socket: &UdpSocket) -> io::Result<()> {
    nix::sys::socket::setsockopt(socket, nix::sys::socket::sockopt::ReceiveTimestampns, &true).map_err(io::Error::from)
}

/// The longest a datagram is believed to have waited in the socket: a larger age (a step of
/// the wall clock between the kernel's stamp and the read) is not trusted.
const MAX_AGE_NS: i64 = 60_000_000_000;

/// Receives one datagram into `buf`: its length, its sender, and how long ago the kernel
/// received it (ns, from its `SO_TIMESTAMPNS` stamp; `None` when the socket gives none). The
/// age is measured against `CLOCK_REALTIME` right after the read, so it holds on any clock:
/// the arrival on the caller's clock is its "now" minus the age. A datagram larger than `buf`
/// is truncated, as by `recv_from`.
pub fn recv_stamped(socket: &UdpSocket, buf: &mut [u8]) -> io::Result<(usize, SocketAddr, Option<i64>)> {
    use nix::sys::socket::{recvmsg, ControlMessageOwned, MsgFlags, SockaddrStorage};
    use nix::sys::time::TimeSpec;
    use std::os::fd::AsRawFd;

    let mut cmsg = nix::cmsg_space!(TimeSpec);
    let mut iov = [io::IoSliceMut::new(buf)];
    let msg = recvmsg::<SockaddrStorage>(socket.as_raw_fd(), &mut iov, Some(&mut cmsg), MsgFlags::empty())
        .map_err(io::Error::from)?;
    let n = msg.bytes;
    let from = msg
        .address
        .and_then(|a| {
            a.as_sockaddr_in()
                .map(|v4| SocketAddr::V4((*v4).into()))
                .or_else(|| a.as_sockaddr_in6().map(|v6| SocketAddr::V6((*v6).into())))
        })
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidData, "a datagram without an IP sender"))?;
    let rx = msg.cmsgs().ok().and_then(|mut c| {
        c.find_map(|m| match m {
            ControlMessageOwned::ScmTimestampns(ts) => Some(ts),
            _ => None,
        })
    });
    let age = rx.and_then(|ts| {
        let now = nix::time::clock_gettime(nix::time::ClockId::CLOCK_REALTIME).ok()?;
        // `time_t` and `c_long` are i64 only on 64-bit targets.
        #[allow(clippy::useless_conversion)]
        let ns = |t: TimeSpec| {
            i64::from(t.tv_sec())
                .saturating_mul(1_000_000_000)
                .saturating_add(i64::from(t.tv_nsec()))
        };
        let age = ns(now).saturating_sub(ns(ts));
        (0..=MAX_AGE_NS).contains(&age).then_some(age)
    });
    Ok((n, from, age))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A datagram read 300 ms after it arrived is stamped with its arrival, not with the read.
    #[test]
    fn a_datagram_read_late_keeps_its_kernel_receive_time() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        enable_kernel_timestamps(&rx).unwrap();
        // Linux turns receive stamping on in deferred work: a datagram right after the first
        // socket asks is stamped when read.
        std::thread::sleep(Duration::from_millis(100));
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(b"late", rx.local_addr().unwrap()).unwrap();
        std::thread::sleep(Duration::from_millis(300));
        let mut buf = [0u8; 64];
        let (n, from, age) = recv_stamped(&rx, &mut buf).unwrap();
        assert_eq!((&buf[..n], from), (&b"late"[..], tx.local_addr().unwrap()));
        let age = age.expect("the kernel stamps the datagram");
        assert!(
            age >= 300_000_000,
            "age {age} ns: the stamp is the read, not the arrival"
        );
    }

    /// Without the socket option there is no stamp, and the datagram is still received.
    #[test]
    fn a_socket_without_timestamps_receives_unstamped() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.send_to(b"x", rx.local_addr().unwrap()).unwrap();
        let mut buf = [0u8; 8];
        let (n, _, age) = recv_stamped(&rx, &mut buf).unwrap();
        assert_eq!((n, age), (1, None));
    }
}
