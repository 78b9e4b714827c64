//! [`LiveView`]: the Foxglove WebSocket protocol for running Multi-Buffer topics.
//!
//! The same [`Logger`] channels as a recording (see [`crate::convert`]), with a WebSocket
//! server as the Foxglove context's sink instead of an MCAP file. Foxglove (or Lichtblick)
//! connects to `ws://HOST:PORT` with the `foxglove.sdk.v1` (or `foxglove.sdk.v1.1`)
//! subprotocol, sees the channels advertised and subscribes to the ones it shows; entries of
//! channels nobody subscribed to are not sent.

use std::sync::Arc;

use foxglove::{WebSocketServer, WebSocketServerHandle};

use crate::capture::{Capture, CaptureOptions, CaptureStats};
use crate::convert::Logger;
use crate::RecordError;

/// Splits `host:port` (port 0 picks a free one).
pub(crate) fn parse_addr(addr: &str) -> Result<(String, u16), RecordError> {
    let bad = || RecordError::BadAddress(addr.to_owned());
    let (host, port) = addr.rsplit_once(':').ok_or_else(bad)?;
    let port: u16 = port.parse().map_err(|_| bad())?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(bad());
    }
    Ok((host.to_owned(), port))
}

/// A Foxglove WebSocket server streaming Multi-Buffer topics live.
pub struct LiveView {
    logger: Arc<Logger>,
    server: Option<WebSocketServerHandle>,
    capture: Option<Capture>,
    port: u16,
}

impl std::fmt::Debug for LiveView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveView").field("port", &self.port).finish()
    }
}

impl LiveView {
    /// Binds `addr` (`host:port`, e.g. `127.0.0.1:8765`; port 0 picks a free one) and streams
    /// `topics` to every connected Foxglove client until [`LiveView::stop`].
    pub fn serve(addr: &str, topics: &[String]) -> Result<LiveView, RecordError> {
        LiveView::serve_with(addr, topics, &CaptureOptions::default())
    }

    /// [`LiveView::serve`] with capture options.
    pub fn serve_with(addr: &str, topics: &[String], options: &CaptureOptions) -> Result<LiveView, RecordError> {
        let mut v = LiveView::bind(addr)?;
        v.capture = Some(Capture::start(v.logger.clone(), topics, options)?);
        Ok(v)
    }

    /// Binds `addr` without capturing: feed it with [`LiveView::log`] (in-process pipelines).
    pub fn bind(addr: &str) -> Result<LiveView, RecordError> {
        let (host, port) = parse_addr(addr)?;
        let logger = Arc::new(Logger::new());
        let server = WebSocketServer::new()
            .name("syncscan")
            .bind(host, port)
            .context(logger.context())
            .start_blocking()?;
        let port = server.port();
        Ok(LiveView {
            logger,
            server: Some(server),
            capture: None,
            port,
        })
    }

    /// The bound port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// Connected clients.
    pub fn client_count(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// The logger (its Foxglove context has the WebSocket sink).
    pub fn logger(&self) -> &Arc<Logger> {
        &self.logger
    }

    /// Sends one wire entry of `topic` to subscribed clients.
    pub fn log(&self, topic: &str, bytes: &[u8], log_time_ns: u64) -> Result<(), RecordError> {
        self.logger.log(topic, bytes, log_time_ns)
    }

    /// Stops capturing and closes the server; returns the capture's per-topic totals.
    pub fn stop(mut self) -> Vec<CaptureStats> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Vec<CaptureStats> {
        let stats = self.capture.take().map(Capture::stop).unwrap_or_default();
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
        stats
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shutdown();
    }
}
