//! Zenoh sessions as gradeflow opens them. Without a config file a session is a peer that
//! listens on loopback only and does not scout by multicast: nothing leaves the machine
//! unless the graph says so. A config file (Zenoh's own json5, see `zenoh/` for templates
//! with TLS, user/password authentication and access control) replaces those defaults;
//! `listen` and `connect` given alongside it still apply.

use std::path::PathBuf;

/// The endpoint a monitoring bridge listens on unless told otherwise.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

#[derive(Debug, Clone, Default)]
pub struct ZenohOptions {
    pub config: Option<PathBuf>,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
}

fn json_list(v: &[String]) -> String {
    serde_json::to_string(v).expect("strings serialise")
}

impl ZenohOptions {
    pub fn config(&self) -> Result<zenoh::Config, String> {
        let mut c = match &self.config {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(|e| format!("cannot read Zenoh config {}: {e}", p.display()))?,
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
                .map_err(|e| format!("bad listen endpoints {:?}: {e}", self.listen))?;
        }
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json_list(&self.connect))
                .map_err(|e| format!("bad connect endpoints {:?}: {e}", self.connect))?;
        }
        Ok(c)
    }

    /// A session that accepts no connections: no listening endpoint, whatever the config
    /// file says, and none of the file's access control, which needs the user names that
    /// only the accepting side of a connection learns.
    pub fn open_outbound_only(&self) -> Result<zenoh::Session, String> {
        let mut config = self.config()?;
        for (k, v) in [
            ("listen/endpoints", "[]"),
            ("access_control/enabled", "false"),
            // Gossip would make it connect to every peer it hears of, trusted or not.
            ("scouting/gossip/enabled", "false"),
        ] {
            config
                .insert_json5(k, v)
                .map_err(|e| format!("cannot set {k}: {e}"))?;
        }
        open(config, self)
    }

    pub fn open(&self) -> Result<zenoh::Session, String> {
        open(self.config()?, self)
    }
}

fn open(config: zenoh::Config, o: &ZenohOptions) -> Result<zenoh::Session, String> {
    {
        use zenoh::Wait;
        zenoh::open(config).wait().map_err(|e| {
            format!(
                "cannot open a Zenoh session (listen {:?}, connect {:?}): {e}",
                o.listen, o.connect
            )
        })
    }
}
