//! The live view's front door: accepts clients that offer only the older
//! `foxglove.websocket.v1` subprotocol (older Foxglove Studio and Lichtblick builds, the npm
//! `@foxglove/ws-protocol` client) as well as `foxglove.sdk.v1` / `foxglove.sdk.v1.1`.
//!
//! The Foxglove SDK's server negotiates only the `foxglove.sdk.*` names, and answers any other
//! offer with HTTP 400, although `foxglove.sdk.v1` is the same protocol as
//! `foxglove.websocket.v1` under a new name. The front listens on the public address, reads each
//! client's HTTP upgrade request (at most [`MAX_HEAD`] bytes, within [`HEAD_TIMEOUT`]), renames
//! an offer of `foxglove.websocket.v1` alone to `foxglove.sdk.v1`, forwards the connection to the
//! SDK server on a private loopback port, renames the accepted subprotocol in the response back,
//! and then copies bytes both ways unchanged. A malformed or oversized request is answered
//! with `400 Bad Request` naming the problem; the next client is served as usual.

use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The legacy subprotocol name.
pub const LEGACY_SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The SDK's name for the same protocol.
pub const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// Largest HTTP request or response head accepted.
pub const MAX_HEAD: usize = 16 * 1024;
/// How long a client may take to send its request head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// A running front: its accept thread stops on [`Front::stop`] or drop.
#[derive(Debug)]
pub struct Front {
    port: u16,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Front {
    /// Listens on `host:port` (port 0 picks one) and forwards every client to `inner`.
    pub fn start(host: &str, port: u16, inner: SocketAddr) -> io::Result<Front> {
        let listener = TcpListener::bind((host, port))?;
        let port = listener.local_addr()?.port();
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name("live-front".into())
            .spawn(move || accept_loop(&listener, inner, &stop2))?;
        Ok(Front {
            port,
            stop,
            thread: Some(thread),
        })
    }

    /// The public port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Stops accepting (connections already forwarded end when either side closes).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        // Relaxed: the flag carries no data; the thread is joined below.
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Front {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: &TcpListener, inner: SocketAddr, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((client, peer)) => {
                let spawned = std::thread::Builder::new()
                    .name("live-front-conn".into())
                    .spawn(move || {
                        if let Err(e) = serve(client, inner) {
                            tracing::debug!(%peer, error = %e, "live view connection ended");
                        }
                    });
                if let Err(e) = spawned {
                    tracing::warn!(error = %e, "cannot start a live view connection thread");
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                tracing::warn!(error = %e, "live view accept failed");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
}

/// Reads an HTTP head (up to the blank line) and whatever followed it in the same reads.
fn read_head(s: &mut TcpStream) -> io::Result<(Vec<u8>, Vec<u8>)> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(end) = find(&buf, b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("HTTP head longer than {MAX_HEAD} bytes"),
            ));
        }
        let n = s.read(&mut chunk)?;
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "connection closed inside the HTTP head",
            ));
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Rewrites the `Sec-WebSocket-Protocol` header(s) of `head`: the offered names are mapped by
/// `map`. Returns the new head and whether any name changed.
fn rewrite_protocols(head: &str, map: impl Fn(&[&str]) -> Option<Vec<String>>) -> (String, bool) {
    let mut out = String::with_capacity(head.len() + 8);
    let mut changed = false;
    for line in head.split_inclusive("\r\n") {
        let body = line.trim_end_matches("\r\n");
        if let Some((name, value)) = body.split_once(':') {
            if name.trim().eq_ignore_ascii_case("sec-websocket-protocol") {
                let offered: Vec<&str> = value.split(',').map(str::trim).collect();
                if let Some(new) = map(&offered) {
                    out.push_str(name);
                    out.push_str(": ");
                    out.push_str(&new.join(", "));
                    out.push_str("\r\n");
                    changed = true;
                    continue;
                }
            }
        }
        out.push_str(line);
    }
    (out, changed)
}

/// The request's offers with the legacy name renamed, if the client offered the legacy name
/// and no name the SDK knows.
fn legacy_offer(offered: &[&str]) -> Option<Vec<String>> {
    let knows_sdk = offered.iter().any(|o| o.starts_with("foxglove.sdk."));
    if knows_sdk || !offered.contains(&LEGACY_SUBPROTOCOL) {
        return None;
    }
    Some(
        offered
            .iter()
            .map(|o| if *o == LEGACY_SUBPROTOCOL { SDK_SUBPROTOCOL } else { o }.to_string())
            .collect(),
    )
}

fn bad_request(client: &mut TcpStream, why: &str) {
    let body = format!("{why}\n");
    let _ = write!(
        client,
        "HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
}

fn serve(mut client: TcpStream, inner: SocketAddr) -> io::Result<()> {
    client.set_nonblocking(false)?;
    client.set_read_timeout(Some(HEAD_TIMEOUT))?;
    let (head, rest) = match read_head(&mut client) {
        Ok(h) => h,
        Err(e) => {
            bad_request(&mut client, &e.to_string());
            return Err(e);
        }
    };
    let Ok(head) = String::from_utf8(head) else {
        bad_request(&mut client, "the HTTP head is not UTF-8");
        return Err(io::Error::new(io::ErrorKind::InvalidData, "HTTP head not UTF-8"));
    };
    let (head, legacy) = rewrite_protocols(&head, legacy_offer);
    let mut server = TcpStream::connect(inner)?;
    server.set_nodelay(true)?;
    client.set_nodelay(true)?;
    server.write_all(head.as_bytes())?;
    server.write_all(&rest)?;
    server.set_read_timeout(Some(HEAD_TIMEOUT))?;
    let (resp, rest) = read_head(&mut server)?;
    let resp = String::from_utf8_lossy(&resp).into_owned();
    let resp = if legacy {
        rewrite_protocols(&resp, |accepted| {
            accepted
                .contains(&SDK_SUBPROTOCOL)
                .then(|| vec![LEGACY_SUBPROTOCOL.to_string()])
        })
        .0
    } else {
        resp
    };
    client.write_all(resp.as_bytes())?;
    client.write_all(&rest)?;
    client.set_read_timeout(None)?;
    server.set_read_timeout(None)?;
    let (mut c2, mut s2) = (client.try_clone()?, server.try_clone()?);
    let down = std::thread::Builder::new()
        .name("live-front-down".into())
        .spawn(move || {
            let _ = io::copy(&mut s2, &mut c2);
            let _ = c2.shutdown(Shutdown::Both);
            let _ = s2.shutdown(Shutdown::Both);
        })?;
    let _ = io::copy(&mut client, &mut server);
    let _ = server.shutdown(Shutdown::Both);
    let _ = client.shutdown(Shutdown::Both);
    let _ = down.join();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_legacy_only_offer_is_renamed() {
        let req = "GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";
        let (out, changed) = rewrite_protocols(req, legacy_offer);
        assert!(changed);
        assert!(out.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"), "{out}");
        assert!(out.ends_with("\r\n\r\n"));
        let both = "GET / HTTP/1.1\r\nsec-websocket-protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n";
        assert_eq!(rewrite_protocols(both, legacy_offer), (both.to_string(), false));
        let none = "GET / HTTP/1.1\r\nHost: x\r\n\r\n";
        assert_eq!(rewrite_protocols(none, legacy_offer), (none.to_string(), false));
    }
}
