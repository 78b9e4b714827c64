//! [`NetConfig`]: how a bridge joins Zenoh (mode, endpoints, scouting), on top of an optional
//! Zenoh configuration file that carries TLS and access control.
//!
//! syncscan does not invent a configuration language for the network: the file is Zenoh's own
//! JSON5 configuration (the format of `zenohd -c`), passed through unchanged, so every Zenoh
//! setting works and is documented upstream. syncscan then applies, on top of it, only what its
//! command line says: the mode, the `listen` and `connect` endpoints, and multicast scouting,
//! which is **off** unless asked for (peers find each other through explicit endpoints).
//! Connecting retries forever, so either side can start first and can be restarted.
//!
//! See the crate docs for TLS and access-control examples of the file.

use std::path::{Path, PathBuf};

use crate::error::ConfigError;

/// The Zenoh node role of a bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// A peer: connects to and accepts other peers directly (the default).
    #[default]
    Peer,
    /// A client: talks only through the routers or peers it connects to.
    Client,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
        }
    }
}

/// Network settings of a bridge, turned into a [`zenoh::Config`] by [`NetConfig::to_zenoh`].
///
/// ```
/// let cfg = syncscan_net::NetConfig::new().listen("tcp/127.0.0.1:7447");
/// let zenoh_cfg = cfg.to_zenoh().expect("valid endpoints");
/// assert!(zenoh_cfg.get_json("listen/endpoints")?.contains("127.0.0.1:7447"));
/// assert_eq!(zenoh_cfg.get_json("scouting/multicast/enabled")?, "false");
/// # Ok::<(), syncscan_net::ZenohError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct NetConfig {
    mode: Mode,
    listen: Vec<String>,
    connect: Vec<String>,
    file: Option<PathBuf>,
    multicast_scouting: bool,
}

impl NetConfig {
    /// A peer with no endpoints, no configuration file and multicast scouting off.
    pub fn new() -> NetConfig {
        NetConfig::default()
    }

    /// Sets the Zenoh mode.
    pub fn mode(mut self, mode: Mode) -> NetConfig {
        self.mode = mode;
        self
    }

    /// Adds an endpoint to listen on (`tcp/0.0.0.0:7447`, `tls/host:7447`,
    /// `unixsock-stream//tmp/syncscan.sock`, `udp/...`).
    pub fn listen(mut self, endpoint: impl Into<String>) -> NetConfig {
        self.listen.push(endpoint.into());
        self
    }

    /// Adds an endpoint to connect to (retried until it answers, and after the link drops).
    pub fn connect(mut self, endpoint: impl Into<String>) -> NetConfig {
        self.connect.push(endpoint.into());
        self
    }

    /// Uses a Zenoh JSON5 configuration file as the base (TLS, access control, ...).
    pub fn config_file(mut self, path: impl Into<PathBuf>) -> NetConfig {
        self.file = Some(path.into());
        self
    }

    /// Enables multicast scouting (off by default: peers meet through explicit endpoints).
    pub fn multicast_scouting(mut self, on: bool) -> NetConfig {
        self.multicast_scouting = on;
        self
    }

    /// The listen endpoints given.
    pub fn listen_endpoints(&self) -> &[String] {
        &self.listen
    }

    /// The connect endpoints given.
    pub fn connect_endpoints(&self) -> &[String] {
        &self.connect
    }

    /// The configuration file given.
    pub fn file(&self) -> Option<&Path> {
        self.file.as_deref()
    }

    /// Validates the endpoints and builds the Zenoh configuration: the file (or Zenoh's
    /// defaults), then mode, endpoints and scouting from these settings. Without a file and
    /// without listen endpoints, the node listens nowhere (no port is opened by accident).
    pub fn to_zenoh(&self) -> Result<zenoh::Config, ConfigError> {
        for e in self.listen.iter().chain(&self.connect) {
            e.parse::<zenoh::config::EndPoint>()
                .map_err(|err| ConfigError::BadEndpoint {
                    endpoint: e.clone(),
                    reason: err.to_string(),
                })?;
        }
        let mut cfg = match &self.file {
            Some(path) => zenoh::Config::from_file(path).map_err(|source| ConfigError::ConfigFile {
                path: path.clone(),
                source,
            })?,
            None => zenoh::Config::default(),
        };
        let set = |cfg: &mut zenoh::Config, key: &'static str, value: String| {
            cfg.insert_json5(key, &value)
                .map_err(|source| ConfigError::Setting { key, source })
        };
        set(&mut cfg, "mode", json_str(self.mode.name()))?;
        if !self.listen.is_empty() || self.file.is_none() {
            set(&mut cfg, "listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set(&mut cfg, "connect/endpoints", json_list(&self.connect))?;
        }
        // Retry connecting forever, in every mode: either side may start first or restart.
        set(&mut cfg, "connect/timeout_ms", "-1".into())?;
        set(&mut cfg, "connect/exit_on_failure", "false".into())?;
        set(
            &mut cfg,
            "scouting/multicast/enabled",
            self.multicast_scouting.to_string(),
        )?;
        Ok(cfg)
    }
}

fn json_str(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

fn json_list(items: &[String]) -> String {
    serde_json::Value::from(items.to_vec()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_endpoints() {
        let err = NetConfig::new().connect("nonsense").to_zenoh().unwrap_err();
        assert!(matches!(err, ConfigError::BadEndpoint { .. }), "{err}");
    }

    #[test]
    fn no_file_no_listen_means_no_listener() {
        let cfg = NetConfig::new().connect("tcp/127.0.0.1:1").to_zenoh().unwrap();
        assert_eq!(cfg.get_json("listen/endpoints").unwrap(), "[]");
        assert!(cfg.get_json("connect/endpoints").unwrap().contains("127.0.0.1:1"));
        assert_eq!(cfg.get_json("mode").unwrap(), "\"peer\"");
    }

    #[test]
    fn file_settings_pass_through() {
        let dir = std::env::temp_dir().join(format!("syncscan-net-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("z.json5");
        std::fs::write(
            &path,
            r#"{ access_control: { enabled: true, default_permission: "deny" },
                 listen: { endpoints: ["tcp/127.0.0.1:17999"] } }"#,
        )
        .unwrap();
        let cfg = NetConfig::new().config_file(&path).to_zenoh().unwrap();
        assert_eq!(cfg.get_json("access_control/enabled").unwrap(), "true");
        assert!(cfg.get_json("listen/endpoints").unwrap().contains("17999"));
        assert_eq!(cfg.get_json("scouting/multicast/enabled").unwrap(), "false");
        let err = NetConfig::new()
            .config_file(dir.join("missing.json5"))
            .to_zenoh()
            .unwrap_err();
        assert!(matches!(err, ConfigError::ConfigFile { .. }), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
