//! Real graphs of real node processes over real iceoryx2, started by the real supervisor.

use gradeflow_core::graph::Graph;
use gradeflow_core::transport::{self, ConsumerPort, EdgeConfig};
use gradeflow_tests::*;
use std::time::{Duration, Instant};

#[test]
fn the_run_summary_breaks_latency_down_by_edge() {
    let _serial = serial();
    let s = Scratch::new("edge-latency");
    // The sink aligns its two inputs: the direct one waits for its partner, which a slow
    // node delays by 60 ms; the slow node's own input and output are quick hops.
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 10.0, dtype = "f32", shape = [64, 64] }
[node.outputs.tensor]
dtype = "f32"
shape = [64, 64]

[[node]]
id = "slow"
exec = "gradeflow-passthrough"
params = { delay_ms = 60.0 }
inputs = { in = "src/tensor" }
[node.outputs.out]
dtype = "f32"
shape = [64, 64]

[[node]]
id = "sink"
exec = "gradeflow-sink"
align = { timeout_ms = 1000 }
inputs = { late = "slow/out", direct = "src/tensor" }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "30"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    assert!(status.success(), "{}", log(&s));
    let summary = s.json("summary.json");
    let p50 = |to: &str| {
        let e = summary["edges"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["to"] == to)
            .unwrap_or_else(|| panic!("no edge into {to}: {summary}"));
        e["latency_p50_ms"]
            .as_f64()
            .unwrap_or_else(|| panic!("{e}"))
    };
    let (waiting, quick_in, quick_out) = (p50("sink.direct"), p50("slow.in"), p50("sink.late"));
    assert!(
        (45.0..150.0).contains(&waiting),
        "sink.direct waits ~60 ms: {summary}"
    );
    assert!(quick_in < 20.0 && quick_out < 20.0, "quick hops: {summary}");
}

#[test]
fn four_node_graph_moves_1000_frames_without_loss() {
    let _serial = serial();
    let s = Scratch::new("lossless");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 1000.0, dtype = "f32", shape = [64, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "a"
exec = "gradeflow-passthrough"
wake = "spin"
inputs = { in = "src/tensor" }
[node.outputs.out]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "b"
exec = "gradeflow-passthrough"
params = { delay_ms = 0.5 }
inputs = { in = "a/out" }
[node.outputs.out]
dtype = "f32"
shape = [64, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/report.json" }
inputs = { x = { from = "b/out", queue = 2 } }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "1000"]);
    let status = wait_for(&mut run, Duration::from_secs(60));
    assert!(status.success(), "run failed: {}", log(&s));
    let report = s.json("report.json");
    let x = &report["inputs"]["x"];
    assert_eq!(
        count(&x["frames"]),
        1000,
        "{report}\n{}\n{}",
        s.json("summary.json"),
        log(&s)
    );
    assert_eq!(
        (count(&x["first_frame"]), count(&x["last_frame"])),
        (0, 999)
    );
    assert_eq!(
        count(&x["gaps"]) + count(&x["repeats"]) + count(&x["corrupt"]),
        0,
        "{report}"
    );
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed");
    for id in ["src", "a", "b", "sink"] {
        assert_eq!(
            count(&node(&summary, id)["frames"]),
            1000,
            "{id}: {summary}"
        );
        assert_eq!(count(&node(&summary, id)["dropped"]), 0, "{id}: {summary}");
    }
    // The slow middle node back-pressured the source instead of losing frames.
    assert!(node(&summary, "sink")["latency_p50_ms"].as_f64().unwrap() > 0.0);
    assert!(node(&summary, "src")["cpu_ms_per_frame"].as_f64().unwrap() > 0.0);
    assert!(node(&summary, "src")["peak_rss_mb"].as_f64().unwrap() > 0.0);
    assert!(
        count(&node(&summary, "src")["minor_faults"]) > 0,
        "{summary}"
    );
}

#[test]
fn latest_only_edge_drops_old_frames_without_stalling_the_producer() {
    let _serial = serial();
    let s = Scratch::new("latest");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 200.0, dtype = "u8", shape = [4096] }
[node.outputs.tensor]
dtype = "u8"
shape = [4096]

[[node]]
id = "slow"
exec = "gradeflow-sink"
params = { delay_ms = 40.0, verify = true, report = "{dir}/report.json" }
inputs = { x = { from = "src/tensor", queue = 1, overflow = "latest" } }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "400"]);
    let status = wait_for(&mut run, Duration::from_secs(30));
    assert!(status.success(), "run failed: {}", log(&s));
    let summary = s.json("summary.json");
    let src = node(&summary, "src");
    let slow = node(&summary, "slow");
    assert_eq!(count(&src["frames"]), 400);
    // 400 frames at 200 Hz take 2 s when nothing stalls the source.
    let hz = src["hz"].as_f64().unwrap();
    assert!(hz > 170.0, "source stalled: {hz} Hz\n{summary}");
    let got = count(&slow["frames"]);
    let dropped = count(&slow["dropped"]);
    assert!(
        got < 200,
        "the slow consumer cannot have taken {got} frames"
    );
    assert!(dropped > 0, "drops must be counted: {summary}");
    // Every frame is accounted for: received or counted as dropped.
    assert_eq!(got + dropped, 400, "{summary}");
    let report = s.json("report.json");
    assert_eq!(count(&report["inputs"]["x"]["corrupt"]), 0);
}

#[test]
fn a_slow_latest_only_consumer_never_holds_back_a_lossless_one_on_the_same_output() {
    let _serial = serial();
    let s = Scratch::new("mixed");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 200.0, dtype = "u8", shape = [4096] }
[node.outputs.tensor]
dtype = "u8"
shape = [4096]

[[node]]
id = "fast"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/fast.json" }
inputs = { x = "src/tensor" }

[[node]]
id = "slow"
exec = "gradeflow-sink"
params = { delay_ms = 40.0 }
inputs = { x = { from = "src/tensor", queue = 1, overflow = "latest" } }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "400"]);
    let status = wait_for(&mut run, Duration::from_secs(30));
    assert!(status.success(), "run failed: {}", log(&s));
    let summary = s.json("summary.json");
    // The output is lossless (for `fast`), yet the sleeping `slow` never stalls it.
    let hz = node(&summary, "src")["hz"].as_f64().unwrap();
    assert!(hz > 170.0, "source stalled: {hz} Hz\n{summary}");
    let fast = s.json("fast.json");
    assert_eq!(count(&fast["inputs"]["x"]["frames"]), 400, "{fast}");
    assert_eq!(count(&fast["inputs"]["x"]["gaps"]), 0);
    assert_eq!(count(&node(&summary, "fast")["dropped"]), 0);
    let slow = node(&summary, "slow");
    let (got, dropped) = (count(&slow["frames"]), count(&slow["dropped"]));
    assert!(got < 200 && dropped > 0, "{summary}");
    assert_eq!(
        got + dropped,
        400,
        "every frame received or counted: {summary}"
    );
}

#[test]
fn killed_node_restarts_and_produces_within_two_seconds() {
    let _serial = serial();
    let s = Scratch::new("restart");
    let graph_path = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 100.0, dtype = "u8", shape = [1024] }
[node.outputs.tensor]
dtype = "u8"
shape = [1024]

[[node]]
id = "pass"
exec = "gradeflow-passthrough"
inputs = { in = "src/tensor" }
restart = { policy = "on-failure", backoff_ms = 100 }
[node.outputs.out]
dtype = "u8"
shape = [1024]

[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { x = { from = "pass/out", overflow = "latest" } }
"#,
    );
    let mut run = start_run(&s, &graph_path, &["--duration", "8s"]);
    let sup = run.id();
    let pid = eventually(Duration::from_secs(5), "the pass node", || {
        node_pid(sup, "pass")
    });

    // Tap both edges as a spare subscriber, as a monitor would.
    let graph = Graph::load(&graph_path).expect("graph");
    transport::quiet_iceoryx2();
    let tap_node = transport::create_iox_node(&format!("tap-{}", s.name)).expect("tap node");
    let tap = |n: &str, o: &str| {
        let cfg = EdgeConfig::for_output(&graph, n, o).unwrap();
        ConsumerPort::open(&tap_node, cfg, 4, None, false).expect("tap")
    };
    let src_tap = tap("src", "tensor");
    let pass_tap = tap("pass", "out");
    let drain = |p: &ConsumerPort| {
        let mut last = None;
        while let Ok(Some(smp)) = p.subscriber.receive() {
            last = Some(*smp.user_header());
        }
        last
    };
    eventually(Duration::from_secs(5), "frames through pass", || {
        drain(&pass_tap)
    });

    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let killed = Instant::now();
    let mut src_frames = vec![];
    let restarted = eventually(
        Duration::from_secs(4),
        "frames from the restarted pass",
        || {
            if let Some(h) = drain(&src_tap) {
                src_frames.push((killed.elapsed(), h.frame_id));
            }
            drain(&pass_tap)
                .filter(|h| h.epoch == 1)
                .map(|_| killed.elapsed())
        },
    );
    assert!(
        restarted < Duration::from_secs(2),
        "restart took {restarted:?}"
    );
    // The source kept producing while pass was down.
    assert!(src_frames.len() >= 2, "source stalled: {src_frames:?}");
    let (_, first) = src_frames[0];
    let (_, last) = *src_frames.last().unwrap();
    assert!(last > first, "source stalled: {src_frames:?}");

    let status = wait_for(&mut run, Duration::from_secs(20));
    assert!(status.success(), "run failed: {}", log(&s));
    let summary = s.json("summary.json");
    assert_eq!(count(&node(&summary, "pass")["restarts"]), 1, "{summary}");
    assert_eq!(count(&node(&summary, "src")["restarts"]), 0);
    assert!(log(&s).contains("restarting pass"), "{}", log(&s));
}

#[test]
fn sigint_stops_the_graph_quickly_and_leaves_nothing_behind() {
    let _serial = serial();
    let s = Scratch::new("sigint");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 50.0, dtype = "f32", shape = [256, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [256, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { x = "src/tensor" }
"#,
    );
    for round in 0..2 {
        let mut run = start_run(&s, &graph, &[]);
        let sup = run.id();
        eventually(Duration::from_secs(5), "both nodes", || {
            (node_pid(sup, "src").is_some() && node_pid(sup, "sink").is_some()).then_some(())
        });
        std::thread::sleep(Duration::from_millis(500));
        unsafe { libc::kill(sup as i32, libc::SIGINT) };
        let t = Instant::now();
        let status = wait_for(&mut run, Duration::from_secs(10));
        let took = t.elapsed();
        assert!(status.success(), "round {round}: {}", log(&s));
        assert!(
            took < Duration::from_secs(2),
            "round {round}: stopping took {took:?}"
        );
        let summary = s.json("summary.json");
        assert_eq!(summary["outcome"], "stopped: interrupted by signal");
        assert!(count(&node(&summary, "sink")["frames"]) > 0, "{summary}");
        assert_eq!(
            leftover_nodes(&s.name),
            0,
            "round {round}: stale iceoryx2 nodes"
        );
    }
}

/// iceoryx2 nodes (alive or dead) that still belong to graph `name`.
fn leftover_nodes(name: &str) -> usize {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let prefix = format!("gradeflow/{name}/");
    let mut n = 0;
    let _ = iceoryx2::node::Node::<ipc::Service>::list(Config::global_config(), |state| {
        let details = match &state {
            NodeState::Alive(v) => v.details().clone(),
            NodeState::Dead(v) => v.details().clone(),
            _ => None,
        };
        if details.is_some_and(|d| d.name().as_str().starts_with(&prefix)) {
            n += 1;
        }
        CallbackProgression::Continue
    });
    n
}

#[test]
fn failing_node_without_restart_stops_the_graph_with_an_error() {
    let _serial = serial();
    let s = Scratch::new("fail");
    script(&s, "crash.sh", "sleep 0.3\necho 'giving up' >&2\nexit 3");
    let graph = s.graph(CRASHING_NODE);
    let t = Instant::now();
    let mut run = start_run(&s, &graph, &[]);
    let status = wait_for(&mut run, Duration::from_secs(10));
    assert_eq!(status.code(), Some(1), "{}", log(&s));
    assert!(t.elapsed() < Duration::from_secs(5));
    let log = log(&s);
    assert!(
        log.contains("node \"crashy\" failed: exit status 3"),
        "{log}"
    );
    assert!(
        log.contains("giving up"),
        "node stderr must be forwarded: {log}"
    );
    let summary = s.json("summary.json");
    assert!(summary["outcome"].as_str().unwrap().starts_with("failed"));
}

#[test]
fn two_inputs_are_aligned_by_frame_id() {
    let _serial = serial();
    let s = Scratch::new("align");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "a"
exec = "gradeflow-synth"
params = { rate_hz = 200.0, dtype = "u8", shape = [100] }
[node.outputs.tensor]
dtype = "u8"
shape = [100]

[[node]]
id = "b"
exec = "gradeflow-synth"
params = { rate_hz = 200.0, dtype = "f32", shape = [10, 10] }
[node.outputs.tensor]
dtype = "f32"
shape = [10, 10]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/report.json" }
inputs = { u = "a/tensor", v = "b/tensor" }
align = { timeout_ms = 500 }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "300"]);
    assert!(
        wait_for(&mut run, Duration::from_secs(30)).success(),
        "{}",
        log(&s)
    );
    let report = s.json("report.json");
    for input in ["u", "v"] {
        let r = &report["inputs"][input];
        assert_eq!(count(&r["frames"]), 300, "{report}");
        assert_eq!(count(&r["gaps"]) + count(&r["corrupt"]), 0, "{report}");
    }
    let summary = s.json("summary.json");
    assert_eq!(count(&node(&summary, "sink")["frames"]), 300);
    assert_eq!(count(&node(&summary, "sink")["dropped"]), 0);
}

#[test]
fn a_second_instance_of_a_running_graph_is_refused() {
    let _serial = serial();
    let s = Scratch::new("twice");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-tick"
[node.outputs.tick]
dtype = "u64"
shape = [1]

[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { t = "src/tick" }
"#,
    );
    let mut first = start_run(&s, &graph, &["--duration", "3s"]);
    let sup = first.id();
    eventually(Duration::from_secs(5), "first instance", || {
        node_pid(sup, "sink")
    });
    let out = std::process::Command::new(bin("gradeflow"))
        .args(["run"])
        .arg(&graph)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("already running"));
    assert!(
        wait_for(&mut first, Duration::from_secs(10)).success(),
        "{}",
        log(&s)
    );
}

#[test]
fn a_node_that_ignores_sigterm_is_killed_after_the_grace_period() {
    let _serial = serial();
    let s = Scratch::new("straggler");
    let script = s.path("stubborn.sh");
    std::fs::write(
        &script,
        "#!/bin/sh\ntrap '' TERM\nwhile true; do sleep 0.05; done\n",
    )
    .unwrap();
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "stubborn"
exec = "./stubborn.sh"
contract = false
"#,
    );
    let mut run = start_run(&s, &graph, &["--duration", "1s", "--grace-ms", "500"]);
    let t = Instant::now();
    let status = wait_for(&mut run, Duration::from_secs(10));
    assert!(status.success(), "{}", log(&s));
    let took = t.elapsed();
    assert!(took < Duration::from_secs(3), "took {took:?}");
    assert!(
        log(&s).contains("stubborn did not stop within 500ms; killing it"),
        "{}",
        log(&s)
    );
}

#[test]
fn nodes_started_by_hand_form_a_graph_without_the_supervisor() {
    let _serial = serial();
    let s = Scratch::new("byhand");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 500.0, dtype = "i16", shape = [8, 8] }
[node.outputs.tensor]
dtype = "i16"
shape = [8, 8]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/report.json" }
inputs = { x = "src/tensor" }
"#,
    );
    let start = |exe: &str, id: &str| {
        std::process::Command::new(bin(exe))
            .arg("--graph")
            .arg(&graph)
            .args(["--node", id])
            .env("GRADEFLOW_MAX_FRAMES", "200")
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut sink = start("gradeflow-sink", "sink");
    let mut src = start("gradeflow-synth", "src");
    assert!(wait_for(&mut src, Duration::from_secs(10)).success());
    assert!(
        wait_for(&mut sink, Duration::from_secs(10)).success(),
        "sink must end at end-of-stream"
    );
    let report = s.json("report.json");
    assert_eq!(count(&report["inputs"]["x"]["frames"]), 200, "{report}");
    assert_eq!(count(&report["inputs"]["x"]["corrupt"]), 0);
}

#[test]
fn ipc_bench_measures_all_three_transports() {
    let _serial = serial();
    let s = Scratch::new("bench");
    let json = s.path("bench.json");
    let out = std::process::Command::new(bin("gradeflow"))
        .args([
            "bench",
            "ipc",
            "--sizes",
            "1K,64K",
            "--count",
            "30",
            "--rounds",
            "3",
            "--pause-us",
            "700",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(records.len(), 6);
    for r in &records {
        for key in ["p50_us", "p99_us", "max_us", "msgs_per_s"] {
            assert!(r[key].as_f64().unwrap() > 0.0, "{r}");
        }
        assert!(r["p50_us"].as_f64() <= r["p99_us"].as_f64());
        assert_eq!(r["pause_us"], 700, "{r}");
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("sdk/raw p50"), "{stdout}");
    assert!(
        stdout.contains("700 µs before each at every size"),
        "{stdout}"
    );
    assert!(stdout.contains("in 3 interleaved rounds"), "{stdout}");
}

#[test]
fn the_default_graph_runs_the_whole_pipeline_without_loss() {
    let _serial = serial();
    let s = Scratch::new("default");
    let text = default_graph();
    // The metrics node writes its report here.
    let mut doc: toml::Table = text.parse().unwrap();
    let metrics_params = doc["node"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|n| n["id"].as_str() == Some("metrics"))
        .unwrap()
        .as_table_mut()
        .unwrap()
        .entry("params")
        .or_insert_with(|| toml::Table::new().into())
        .as_table_mut()
        .unwrap();
    metrics_params.insert("report".into(), "{dir}/metrics.json".into());
    let text = toml::to_string(&doc).unwrap();
    let graph = s.graph(&text);
    let mut run = start_run(&s, &graph, &["--frames", "20"]);
    assert!(
        wait_for(&mut run, Duration::from_secs(90)).success(),
        "{}",
        log(&s)
    );
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    let scored = scored_by_metrics(&text, 20);
    for id in [
        "radar",
        "camera",
        "fft",
        "cfar",
        "radar_depth",
        "rgb_guidance",
        "diffusion",
        "metrics",
    ] {
        // metrics publishes a document per scored frame.
        let frames = if id == "metrics" { scored } else { 20 };
        assert_eq!(
            count(&node(&summary, id)["frames"]),
            frames,
            "{id}: {summary}"
        );
        assert_eq!(count(&node(&summary, id)["dropped"]), 0, "{id}: {summary}");
    }
    // The graph's CPU per frame is every node's CPU over the sources' frames.
    assert_eq!(summary["source_frames"], 20, "{summary}");
    let nodes_cpu: f64 = summary["nodes"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n["cpu_ms"].as_f64().unwrap())
        .sum();
    let per_frame = summary["cpu_ms_per_frame"].as_f64().unwrap();
    assert!(nodes_cpu > 0.0 && (per_frame * 20.0 - nodes_cpu).abs() < 1e-6 * nodes_cpu);
    let metrics = s.json("metrics.json");
    for method in ["cfar", "radar_depth", "grade"] {
        let all = &metrics[method]["all"];
        assert_eq!(all["frames"], scored, "{method}: {metrics}");
        let mae = all["metrics"]["MAE"]["median"].as_f64().unwrap();
        assert!(mae.is_finite() && mae > 0.0, "{method}: {metrics}");
        assert!(
            all["metrics"]["LPIPS"].is_null(),
            "no LPIPS network: {metrics}"
        );
    }
}

fn script(s: &Scratch, name: &str, body: &str) {
    let path = s.path(name);
    std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
    std::fs::set_permissions(&path, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
}

/// A 20 Hz tick into a sink, as a string literal (so that graphs can extend it in `concat!`).
macro_rules! tick_to_sink {
    () => {
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-tick"
params = { rate_hz = 20.0 }
[node.outputs.tick]
dtype = "u64"
shape = [1]

[[node]]
id = "sink"
exec = "gradeflow-sink"
inputs = { t = "src/tick" }
"#
    };
}

const TICK_TO_SINK: &str = tick_to_sink!();

const CRASHING_NODE: &str = concat!(
    tick_to_sink!(),
    r#"
[[node]]
id = "crashy"
exec = "./crash.sh"
contract = false
"#
);

/// Runs `graph` with `env` and returns its log once the supervisor exits, asserting what a
/// configuration error must give: exit status 1, within 5 s although restarts are allowed.
fn fails_at_once(s: &Scratch, graph: &std::path::Path, env: &[(&str, &str)]) -> String {
    let t = Instant::now();
    let mut run = start_run_with_env(s, graph, &["--duration", "20s"], env);
    let status = wait_for(&mut run, Duration::from_secs(15));
    let log = log(s);
    assert_eq!(status.code(), Some(1), "{log}");
    assert!(t.elapsed() < Duration::from_secs(5), "{log}");
    log
}

#[test]
fn a_configuration_error_fails_the_graph_at_once_and_is_never_restarted() {
    let _serial = serial();
    let s = Scratch::new("config-error");
    // What a node does on a bad param, model or contract (the SDK's exit status for them).
    script(
        &s,
        "crash.sh",
        "sleep 0.2\necho ' ERROR param \"model\": /x/y.onnx: not an ONNX file' >&2\nexit 78",
    );
    let graph = s.graph(&format!(
        "{CRASHING_NODE}restart = {{ policy = \"on-failure\", max_restarts = 5 }}\n"
    ));
    let log = fails_at_once(&s, &graph, &[]);
    assert!(!log.contains("restarting crashy"), "{log}");
    assert!(
        log.contains(
            "node \"crashy\" failed: configuration error, not restarted: param \"model\": /x/y.onnx: not an ONNX file"
        ),
        "{log}"
    );
}

#[test]
fn a_misspelt_heap_policy_fails_each_node_at_once_as_a_configuration_error() {
    let _serial = serial();
    let s = Scratch::new("heap-policy");
    // The sink's restart policy would restart it, were the error not one of configuration.
    let graph = s.graph(&format!(
        "{TICK_TO_SINK}restart = {{ policy = \"on-failure\", max_restarts = 5 }}\n"
    ));
    let log = fails_at_once(&s, &graph, &[("GRADEFLOW_HEAP", "sytem")]);
    assert!(!log.contains("restarting"), "{log}");
    assert!(
        log.contains(
            r#"configuration error, not restarted: GRADEFLOW_HEAP="sytem": expected "retain" or "system""#
        ),
        "{log}"
    );
}

#[test]
fn the_restart_budget_counts_within_its_window_not_over_the_lifetime() {
    let _serial = serial();
    // Crashes 0.2 s after each start; restarts come about 0.9 s apart.
    let crash = "sleep 0.2\necho ' ERROR lost the device' >&2\nexit 1";
    let restart = "restart = { policy = \"on-failure\", max_restarts = 3, backoff_ms = 700, max_backoff_ms = 700";

    // At most 3 restarts in any 2 s: a node that crashes now and then runs on.
    let s = Scratch::new("window");
    script(&s, "crash.sh", crash);
    let graph = s.graph(&format!(
        "{CRASHING_NODE}{restart}, restart_window_s = 2 }}\n"
    ));
    let mut run = start_run(&s, &graph, &["--duration", "6s"]);
    let status = wait_for(&mut run, Duration::from_secs(20));
    let text = log(&s);
    assert!(status.success(), "{text}");
    let summary = s.json("summary.json");
    assert_eq!(summary["outcome"], "stopped: duration reached", "{summary}");
    let restarts = count(&node(&summary, "crashy")["restarts"]);
    assert!(
        restarts > 3,
        "more restarts than the budget, spread out: {restarts}\n{text}"
    );
    // The same error from every incarnation is shown once.
    assert_eq!(text.matches("lost the device").count(), 1, "{text}");

    // In a 60 s window the fourth crash within a few seconds ends the graph.
    let s = Scratch::new("window");
    script(&s, "crash.sh", crash);
    let graph = s.graph(&format!(
        "{CRASHING_NODE}{restart}, restart_window_s = 60 }}\n"
    ));
    let mut run = start_run(&s, &graph, &["--duration", "20s"]);
    let status = wait_for(&mut run, Duration::from_secs(20));
    let text = log(&s);
    assert_eq!(status.code(), Some(1), "{text}");
    assert!(
        text.contains("node \"crashy\" failed: exit status 1 after 3 restarts within 60 s (max_restarts reached): lost the device"),
        "{text}"
    );
}
