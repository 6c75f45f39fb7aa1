//! The Zenoh key space of a graph. Data keys are readable paths; keys of gradeflow's own
//! bookkeeping start with an `@` chunk, which Zenoh wildcards never match, so a subscriber
//! to `gradeflow/<graph>/**` sees data only.
//!
//! | key | what |
//! |---|---|
//! | `gradeflow/<graph>/<node>/<output>` | raw tensor (`gradeflow_core::wire`) |
//! | `…/<output>/image` | ROS 2 `sensor_msgs/msg/Image`, CDR |
//! | `…/<output>/preview` | PNG preview (depth colourised) |
//! | `…/<output>/json` | JSON (metrics documents, small tensors) |
//! | `<any of the above>/latest` | query: the latest sample |
//! | `gradeflow/<graph>/@status` | query: node health, JSON |
//! | `gradeflow/<graph>/@alive/<node>` | liveliness token of a running node |
//! | `gradeflow/<graph>/@import/<node>/<output>/<host>` | liveliness: a host's link reads that output |

use crate::encode::Format;

/// The key of a port's raw tensors.
pub fn port_key(graph: &str, port: &str) -> String {
    format!("gradeflow/{graph}/{port}")
}

/// The key of a port's tensors in `format`.
pub fn format_key(graph: &str, port: &str, format: Format) -> String {
    match format.suffix() {
        Some(s) => format!("gradeflow/{graph}/{port}/{s}"),
        None => port_key(graph, port),
    }
}

/// The key that answers queries for the latest sample of `key`.
pub fn latest_key(key: &str) -> String {
    format!("{key}/latest")
}

/// The key that answers node health queries.
pub fn status_key(graph: &str) -> String {
    format!("gradeflow/{graph}/@status")
}

/// The liveliness token of a running node.
pub fn alive_key(graph: &str, node: &str) -> String {
    format!("gradeflow/{graph}/@alive/{node}")
}

/// The liveliness token by which `host`'s link announces that it reads `port`.
pub fn import_key(graph: &str, port: &str, host: &str) -> String {
    format!("gradeflow/{graph}/@import/{port}/{host}")
}

/// The port (`node/output`) and format a data key names, for a graph's key.
pub fn parse_data_key<'k>(graph: &str, key: &'k str) -> Option<(&'k str, Format)> {
    let rest = key
        .strip_prefix("gradeflow/")?
        .strip_prefix(graph)?
        .strip_prefix('/')?;
    let parts: Vec<&str> = rest.split('/').collect();
    match parts.as_slice() {
        [_, _] => Some((rest, Format::Raw)),
        [n, _, s] => {
            let format = Format::from_suffix(s)?;
            Some((&rest[..rest.len() - s.len() - 1], format)).filter(|_| !n.starts_with('@'))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        for f in [Format::Raw, Format::RosImage, Format::Preview, Format::Json] {
            let k = format_key("g", "radar_depth/depth", f);
            assert_eq!(parse_data_key("g", &k), Some(("radar_depth/depth", f)));
        }
        assert_eq!(parse_data_key("g", &status_key("g")), None);
        assert_eq!(parse_data_key("other", &port_key("g", "a/b")), None);
    }
}
