//! Delivery profiles: `[profile.NAME]` tables that `gradeflow run --profile NAME` applies
//! to the graph's inputs, like ROS 2's QoS presets ([`super::spec::ProfileSpec`]).

use super::Graph;

impl Graph {
    /// The graph with profile `name` applied to every input ([`super::spec::ProfileSpec`]).
    pub fn with_profile(mut self, name: &str) -> Result<Graph, String> {
        let Some(profile) = self
            .spec
            .profile
            .get(name)
            .map(|p| super::spec::ProfileSpec::clone(p))
        else {
            let known: Vec<&str> = self.spec.profile.keys().map(String::as_str).collect();
            return Err(format!(
                "{}: no profile {name:?} (the graph has: {})",
                self.path.display(),
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            ));
        };
        for node in &mut self.spec.node {
            let node = &mut **node;
            let overrides = profile.for_node(&node.id);
            for input in node.inputs.values_mut() {
                overrides.apply(&mut input.0);
            }
        }
        self.profile = Some(name.to_string());
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Overflow;

    const GRAPH: &str = r#"
[graph]
name = "p"

[profile.live]
queue = 2
overflow = "latest"
max_age_ms = 200
[profile.live.node.b]
queue = 8

[[node]]
id = "a"
exec = "gradeflow-tick"
[node.outputs.tick]
dtype = "u64"
shape = [1]

[[node]]
id = "b"
exec = "gradeflow-sink"
inputs = { t = { from = "a/tick", queue = 5 } }

[[node]]
id = "c"
exec = "gradeflow-sink"
inputs = { t = "a/tick" }
"#;

    fn input<'g>(g: &'g Graph, node: &str) -> &'g crate::graph::InputTable {
        &g.node(node).unwrap().inputs["t"].0
    }

    #[test]
    fn a_profile_replaces_its_keys_on_every_input_and_per_node_keys_on_top() {
        let g = Graph::parse("p.toml", GRAPH.to_string()).unwrap();
        assert_eq!(input(&g, "b").queue, 5);
        assert_eq!(input(&g, "b").overflow, Overflow::Block);
        let live = g.with_profile("live").unwrap();
        assert_eq!(live.profile.as_deref(), Some("live"));
        let (b, c) = (input(&live, "b"), input(&live, "c"));
        assert_eq!(
            (b.queue, b.overflow, b.max_age_ms),
            (8, Overflow::Latest, Some(200))
        );
        assert_eq!(
            (c.queue, c.overflow, c.max_age_ms),
            (2, Overflow::Latest, Some(200))
        );
    }

    #[test]
    fn an_unknown_profile_or_node_is_refused_by_name() {
        let g = Graph::parse("p.toml", GRAPH.to_string()).unwrap();
        let e = g.clone().with_profile("fast").unwrap_err();
        assert!(
            e.contains("no profile \"fast\" (the graph has: live)"),
            "{e}"
        );
        // A profile naming a node the graph lacks is refused with the graph (check_profiles).
        let text = GRAPH.replace("[profile.live.node.b]", "[profile.live.node.x]");
        let e = Graph::parse("p.toml", text).unwrap_err().to_string();
        assert!(e.contains("the graph has no node \"x\""), "{e}");
    }
}
