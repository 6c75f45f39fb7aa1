//! Zenoh sessions as gradeflow opens them. Without a config file a session is a peer that
//! listens on loopback only and does not scout by multicast: nothing leaves the machine
//! unless the graph says so. A config file (Zenoh's own json5, see `zenoh/` for templates
//! with TLS, user/password authentication and access control) replaces those defaults;
//! `listen` and `connect` given alongside it still apply.

use gradeflow_core::error::{Context, ErrorKind, Result};
use std::path::PathBuf;

/// The endpoint a monitoring bridge listens on unless told otherwise.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// How to open a session: the params a bridge or link takes.
#[derive(Debug, Clone, Default)]
pub struct ZenohOptions {
    /// A Zenoh json5 config file, replacing the loopback-only defaults.
    pub config: Option<PathBuf>,
    /// Endpoints to listen on (replacing the config's).
    pub listen: Vec<String>,
    /// Endpoints to connect to (replacing the config's).
    pub connect: Vec<String>,
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialise")
}

impl ZenohOptions {
    /// The session's config: the file's, else a loopback-only peer without multicast, with
    /// `listen` and `connect` applied.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut c = match &self.config {
            Some(p) => zenoh::Config::from_file(p)
                .with_context(ErrorKind::Configuration, || {
                    format!("cannot read Zenoh config {}", p.display())
                })?,
            None => {
                let mut c = zenoh::Config::default();
                let set = |c: &mut zenoh::Config, k: &str, v: &str| {
                    c.insert_json5(k, v).expect("valid built-in Zenoh setting")
                };
                set(&mut c, "mode", r#""peer""#);
                set(&mut c, "scouting/multicast/enabled", "false");
                // Zenoh's own default listens on every interface.
                set(&mut c, "listen/endpoints", r#"["tcp/127.0.0.1:0"]"#);
                c
            }
        };
        if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &json_list(&self.listen))
                .with_context(ErrorKind::Configuration, || {
                    format!("bad listen endpoints {:?}", self.listen)
                })?;
        }
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json_list(&self.connect))
                .with_context(ErrorKind::Configuration, || {
                    format!("bad connect endpoints {:?}", self.connect)
                })?;
        }
        Ok(c)
    }

    /// The config of a session that accepts no connections: no listening endpoint,
    /// whatever the config file says, and none of the file's access control, which needs
    /// the user names that only the accepting side of a connection learns.
    pub fn outbound_only_config(&self) -> Result<zenoh::Config> {
        let mut config = self.config()?;
        for (k, v) in [
            ("listen/endpoints", "[]"),
            ("access_control/enabled", "false"),
            // Gossip would make it connect to every peer it hears of, trusted or not.
            ("scouting/gossip/enabled", "false"),
        ] {
            config
                .insert_json5(k, v)
                .with_context(ErrorKind::Configuration, || format!("cannot set {k}"))?;
        }
        Ok(config)
    }

    /// Open a session of [`outbound_only_config`](Self::outbound_only_config).
    pub fn open_outbound_only(&self) -> Result<zenoh::Session> {
        open(self.outbound_only_config()?, self)
    }

    /// Open a session of [`config`](Self::config).
    pub fn open(&self) -> Result<zenoh::Session> {
        open(self.config()?, self)
    }
}

fn open(config: zenoh::Config, o: &ZenohOptions) -> Result<zenoh::Session> {
    use zenoh::Wait;
    zenoh::open(config)
        .wait()
        .with_context(ErrorKind::Transport, || {
            format!(
                "cannot open a Zenoh session (listen {:?}, connect {:?})",
                o.listen, o.connect
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(c: &zenoh::Config, key: &str) -> String {
        c.get_json(key).unwrap()
    }

    #[test]
    fn without_a_file_sessions_stay_on_loopback_and_never_multicast() {
        let c = ZenohOptions::default().config().unwrap();
        assert_eq!(get(&c, "mode"), r#""peer""#);
        assert_eq!(get(&c, "listen/endpoints"), r#"["tcp/127.0.0.1:0"]"#);
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
        let c = ZenohOptions {
            listen: vec![DEFAULT_ENDPOINT.into()],
            ..ZenohOptions::default()
        }
        .config()
        .unwrap();
        assert_eq!(get(&c, "listen/endpoints"), r#"["tcp/127.0.0.1:7447"]"#);
    }

    #[test]
    fn the_writing_end_of_a_link_accepts_no_connections() {
        let file =
            std::env::temp_dir().join(format!("gradeflow-zenoh-{}.json5", std::process::id()));
        std::fs::write(
            &file,
            r#"{ listen: { endpoints: ["tcp/0.0.0.0:7447"] }, access_control: { enabled: true, default_permission: "deny" } }"#,
        )
        .unwrap();
        let o = ZenohOptions {
            config: Some(file.clone()),
            connect: vec!["tcp/127.0.0.1:7448".into()],
            ..ZenohOptions::default()
        };
        assert_eq!(
            get(&o.config().unwrap(), "listen/endpoints"),
            r#"["tcp/0.0.0.0:7447"]"#
        );
        let c = o.outbound_only_config().unwrap();
        std::fs::remove_file(&file).unwrap();
        assert_eq!(get(&c, "listen/endpoints"), "[]");
        assert_eq!(get(&c, "access_control/enabled"), "false");
        assert_eq!(get(&c, "scouting/gossip/enabled"), "false");
        assert_eq!(get(&c, "connect/endpoints"), r#"["tcp/127.0.0.1:7448"]"#);
    }
}
