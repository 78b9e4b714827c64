//! [`LiveView`]: the Foxglove WebSocket protocol for running Multi-Buffer topics.
//!
//! The same [`Logger`] channels as a recording (see [`crate::convert`]), with a WebSocket
//! server as the Foxglove context's sink instead of an MCAP file. Foxglove (or Lichtblick)
//! connects to `ws://HOST:PORT` with the `foxglove.sdk.v1` (or `foxglove.sdk.v1.1`)
//! subprotocol, sees the channels advertised and subscribes to the ones it shows; entries of
//! channels nobody subscribed to are not sent.
//!
//! Every channel of the captured topics is advertised when the capture attaches (before the
//! first entry). The latched channels, `/tf_static` and the `syncscan/<topic>.info` sensor
//! descriptions, send their newest message to a client when it subscribes, however late. The
//! other raw `syncscan/<topic>` channels are not served unless asked for
//! ([`LiveOptions::raw`]): Foxglove cannot show them and they would double the traffic.

use std::sync::{Arc, Weak};

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{PartialMetadata, WebSocketServer, WebSocketServerHandle};

use crate::capture::{Capture, CaptureOptions, CaptureStats};
use crate::convert::{Logger, LoggerOptions, WIRE_CHANNEL_PREFIX};
use crate::front::Front;
use crate::RecordError;

/// Options of the live view.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LiveOptions {
    /// Also serve the raw `syncscan/<topic>` wire channels of data streams (the `.info` ones
    /// are always served).
    pub raw: bool,
}

/// Re-sends a latched channel's newest message to the client that subscribes to it.
struct Latch(Weak<Logger>);

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let (Some(logger), Some(sink)) = (self.0.upgrade(), client.sink_id()) else {
            return;
        };
        if let Some(m) = logger.latched(channel.id()) {
            m.channel
                .log_with_meta_to_sink(&m.bytes, PartialMetadata::with_log_time(m.log_time), Some(sink));
        }
    }
}

/// A Foxglove WebSocket server (the SDK's, on a private loopback port) behind the
/// [`Front`] that also accepts the legacy subprotocol.
pub(crate) struct LiveServer {
    server: Option<WebSocketServerHandle>,
    front: Option<Front>,
    port: u16,
}

impl LiveServer {
    /// The public port.
    pub(crate) fn port(&self) -> u16 {
        self.port
    }

    /// Connected clients.
    pub(crate) fn client_count(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Stops accepting, then closes the server (and with it every connection).
    pub(crate) fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(f) = self.front.take() {
            f.stop();
        }
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Starts a Foxglove WebSocket server on `logger`'s context at `addr`.
pub(crate) fn start_server(logger: &Arc<Logger>, addr: &str, options: &LiveOptions) -> Result<LiveServer, RecordError> {
    let (host, port) = parse_addr(addr)?;
    let raw = options.raw;
    let server = WebSocketServer::new()
        .name("syncscan")
        .bind("127.0.0.1", 0)
        .channel_filter_fn(move |ch| {
            raw || !ch.topic().starts_with(WIRE_CHANNEL_PREFIX) || ch.topic().ends_with(".info")
        })
        .listener(Arc::new(Latch(Arc::downgrade(logger))))
        .context(logger.context())
        .start_blocking()?;
    let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
    let front = Front::start(&host, port, inner).map_err(|e| RecordError::Bind {
        addr: addr.to_owned(),
        source: e,
    })?;
    Ok(LiveServer {
        port: front.port(),
        server: Some(server),
        front: Some(front),
    })
}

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
    server: Option<LiveServer>,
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
        LiveView::serve_configured(addr, topics, options, &LiveOptions::default(), LoggerOptions::default())
    }

    /// [`LiveView::serve`] with capture, live and logger options (the wall-clock offset, the
    /// local frame).
    pub fn serve_configured(
        addr: &str,
        topics: &[String],
        capture: &CaptureOptions,
        live: &LiveOptions,
        logger: LoggerOptions,
    ) -> Result<LiveView, RecordError> {
        // Whole entries on the raw channels (served only with `live.raw`).
        let logger = LoggerOptions {
            whole_raw: true,
            ..logger
        };
        let logger = Arc::new(Logger::with_options(foxglove::Context::new(), logger));
        let mut v = LiveView::bind_with(addr, logger, live)?;
        v.capture = Some(Capture::start(v.logger.clone(), topics, capture)?);
        Ok(v)
    }

    /// Binds `addr` without capturing: feed it with [`LiveView::log`] (in-process pipelines).
    pub fn bind(addr: &str) -> Result<LiveView, RecordError> {
        let options = LoggerOptions {
            whole_raw: true,
            ..Default::default()
        };
        LiveView::bind_with(addr, Arc::new(Logger::configured(options)), &LiveOptions::default())
    }

    /// [`LiveView::bind`] with a given logger (its options place messages in time and space)
    /// and live options.
    pub fn bind_with(addr: &str, logger: Arc<Logger>, options: &LiveOptions) -> Result<LiveView, RecordError> {
        let server = start_server(&logger, addr, options)?;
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
            s.stop();
        }
        stats
    }
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.shutdown();
    }
}
