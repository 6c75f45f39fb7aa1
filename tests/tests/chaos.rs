//! Seeded chaos over the default graph: every kind of node is SIGKILLed once, in a random
//! order at random times, while the graph runs. Every node must produce again within 2 s
//! of each restart and keep up afterwards, and at the end every edge must balance: each
//! frame published is received, lost in a ring, or missed while an end was down, and each
//! frame received is delivered or dropped for a counted reason.
//!
//! `GRADEFLOW_CHAOS_SEED=N` replays another schedule (the seed is printed on failure).

use gradeflow_core::counters::{Counters, InputCount, OutputCount};
use gradeflow_core::graph::Graph;
use gradeflow_core::supervisor::counters_path;
use gradeflow_tests::*;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Frames the sources emit (10 Hz): long enough for one kill of each of the 10 nodes 4 s
/// apart, after 2 s, and the last one's 4 s of watching. The sources keep the run's clock
/// through restarts (`NodeContext::pacer`), so the run ends `FRAMES / 10` s after it started.
const FRAMES: u64 = 460;
const RESUME_WITHIN: Duration = Duration::from_secs(2);
const KILL_EVERY: Duration = Duration::from_secs(4);

/// One node's progress as its counters show it: frames published (sinks: delivered).
struct Watched {
    id: String,
    counters: PathBuf,
    ports: (usize, usize),
}

impl Watched {
    fn progress(&self) -> u64 {
        let Ok(s) = Counters::read(&self.counters, self.ports.0, self.ports.1) else {
            return 0;
        };
        if self.ports.1 > 0 {
            (0..self.ports.1)
                .map(|o| s.output(o, OutputCount::Published))
                .max()
                .unwrap_or(0)
        } else {
            (0..self.ports.0)
                .map(|i| s.input(i, InputCount::Delivered))
                .sum()
        }
    }
}

fn chaos_graph(s: &Scratch, port: u16) -> PathBuf {
    let text = default_graph();
    // metrics scores every frame here, so that its output rate shows it keeping up after
    // each kill like every other node's, and the end-to-end count below is per frame.
    let sampled = "params = { score_every = 5 }";
    assert!(
        text.contains(sampled),
        "graph.toml's metrics params changed: update this test"
    );
    let text = text.replace(sampled, "params = { score_every = 1 }");
    // Every kind of node: sources, single- and multi-input, and two sinks (a bridge serving
    // remote monitors over Zenoh, and a plain one).
    let extra = format!(
        r#"
[[node]]
id = "bridge"
exec = "gradeflow-bridge"
params = {{ listen = ["tcp/127.0.0.1:{port}"] }}
restart = {{ policy = "on-failure" }}
[node.inputs]
depth = {{ from = "diffusion/depth", queue = 1, overflow = "latest" }}
metrics = {{ from = "metrics/metrics", queue = 1, overflow = "latest" }}

[[node]]
id = "sink"
exec = "gradeflow-sink"
restart = {{ policy = "on-failure" }}
inputs = {{ depth = "diffusion/depth" }}
"#
    );
    s.graph(&(text + &extra))
}

#[test]
fn every_node_survives_a_sigkill_and_every_edge_balances() {
    let _serial = serial();
    let seed: u64 = std::env::var("GRADEFLOW_CHAOS_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(12);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let s = Scratch::new("chaos");
    let graph_path = chaos_graph(&s, free_port());
    let graph = Graph::load(&graph_path).expect("graph");
    let watched: Vec<Watched> = graph
        .nodes()
        .map(|n| {
            let id = (*n.id).clone();
            Watched {
                counters: counters_path(&s.name, &id),
                ports: (n.inputs.len(), n.outputs.len()),
                id,
            }
        })
        .collect();
    let mut victims: Vec<String> = watched.iter().map(|w| w.id.clone()).collect();
    victims.shuffle(&mut rng);

    let mut run = start_run(&s, &graph_path, &["--frames", &FRAMES.to_string()]);
    let sup = run.id();
    let started = Instant::now();
    let by_id = |id: &str| watched.iter().find(|w| w.id == id).unwrap();
    // The graph is up when the end of the pipeline produces.
    eventually(Duration::from_secs(30), "the first metrics frame", || {
        (by_id("metrics").progress() > 0).then_some(())
    });
    let mut report = vec![];
    let mut next_kill = Instant::now() + Duration::from_secs(2);
    for victim in &victims {
        std::thread::sleep(next_kill.saturating_duration_since(Instant::now()));
        macro_rules! fail {
            ($($what:tt)*) => {{
                let _ = run.kill();
                panic!(
                    "seed {seed}, killing {victim}: {}\n{}\n{}",
                    format!($($what)*),
                    report.join("\n"),
                    log(&s)
                )
            }};
        }
        let Some(pid) = node_pid(sup, victim) else {
            fail!("no process")
        };
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        let killed = Instant::now();
        let restarted = loop {
            match node_pid(sup, victim) {
                Some(p) if p != pid => break Instant::now(),
                _ if killed.elapsed() > Duration::from_secs(5) => fail!("not restarted"),
                _ => std::thread::sleep(Duration::from_millis(5)),
            }
        };
        // Every node, not just the victim, produces a new frame within 2 s of the restart.
        let before: Vec<u64> = watched.iter().map(Watched::progress).collect();
        let mut resumed: BTreeMap<&str, Duration> = BTreeMap::new();
        loop {
            for (w, b) in watched.iter().zip(&before) {
                if !resumed.contains_key(w.id.as_str()) && w.progress() > *b {
                    resumed.insert(&w.id, restarted.elapsed());
                }
            }
            if resumed.len() == watched.len() {
                break;
            }
            if restarted.elapsed() > RESUME_WITHIN {
                let stalled: Vec<&str> = watched
                    .iter()
                    .map(|w| w.id.as_str())
                    .filter(|id| !resumed.contains_key(id))
                    .collect();
                fail!("no new frame within {RESUME_WITHIN:?} from {stalled:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        // And keeps going: until the next kill every node makes at least a quarter of the
        // radar source's frames (a consumer that realigned only once would stall here; on
        // two cores the slowest node catching up on its backlog gets less than its share).
        let window = (killed + KILL_EVERY).saturating_duration_since(Instant::now());
        let at = |w: &Watched| w.progress();
        let before: Vec<u64> = watched.iter().map(at).collect();
        std::thread::sleep(window);
        let rates: BTreeMap<&str, u64> = watched
            .iter()
            .zip(&before)
            .map(|(w, b)| (w.id.as_str(), at(w) - b))
            .collect();
        let radar = rates["radar"];
        let slowest = *rates.values().min().unwrap();
        let (last, last_ms) = resumed
            .iter()
            .max_by_key(|(_, t)| **t)
            .map(|(id, t)| (*id, t.as_millis()))
            .unwrap();
        report.push(format!(
            "t={:5.1}s killed {victim:<12} restarted after {:4} ms, all resumed within {last_ms:4} ms \
             (last: {last}), frames in the next {:.1} s: radar {radar}, slowest {slowest}",
            killed.duration_since(started).as_secs_f64(),
            restarted.duration_since(killed).as_millis(),
            window.as_secs_f64(),
        ));
        if slowest * 4 < radar {
            fail!("a node fell behind after the restart: {rates:?}");
        }
        next_kill = killed + KILL_EVERY;
    }
    let status = wait_for(&mut run, Duration::from_secs(120));
    let summary = s.json("summary.json");
    let report = report.join("\n");
    assert!(status.success(), "seed {seed}\n{report}\n{}", log(&s));
    assert_eq!(summary["outcome"], "completed", "{summary}");

    // Every edge balances, nothing is held at the end, and what was lost to the restarts
    // stays within what a restart can cost: the frames of a few seconds at 10 Hz.
    let edges = summary["edges"].as_array().expect("edges");
    assert_eq!(edges.len(), 15, "every edge of the graph: {summary}");
    for e in edges {
        assert_edge_balances(e, &format!("seed {seed}"));
        let n = |k: &str| e[k].as_u64().unwrap_or_else(|| panic!("{k} in {e}"));
        assert_eq!(n("held"), 0, "drained at the end: {e}");
        assert!(
            n("missed") + n("lost_in_crash") <= 60,
            "seed {seed}: {e}\n{report}"
        );
    }
    // End to end: the metrics node scored most frames despite eight kills.
    let metrics = summary["nodes"]["metrics"]["frames"].as_u64().unwrap();
    assert!(
        metrics * 10 >= FRAMES * 6,
        "metrics scored {metrics} of {FRAMES}: {summary}"
    );
    for id in &victims {
        assert_eq!(summary["nodes"][id]["restarts"], 1, "{id}: {summary}");
    }
    eprintln!("seed {seed}\n{report}");
}
