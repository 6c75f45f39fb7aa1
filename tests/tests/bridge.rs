//! The Zenoh bridge with real Zenoh peers on loopback: `gradeflow monitor` against a
//! running graph, a graph split across two supervisors, and a secured link that refuses
//! peers without credentials, drops what a read-only peer tries to publish, and counts the
//! malformed messages a trusted peer sends.

use gradeflow_core::tensor::{DType, TensorHeader};
use gradeflow_tests::*;
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use zenoh::Wait;

fn start_host(s: &Scratch, graph: &std::path::Path, host: &str, args: &[&str]) -> Child {
    let log = std::fs::File::create(s.path(&format!("{host}.log"))).unwrap();
    Command::new(bin("gradeflow"))
        .arg("run")
        .arg(graph)
        .args(["--host", host, "--status-every", "0", "--summary"])
        .arg(s.path(&format!("{host}.json")))
        .args(args)
        .current_dir(s.dir.path())
        .stdin(Stdio::null())
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap()
}

fn host_log(s: &Scratch, host: &str) -> String {
    std::fs::read_to_string(s.path(&format!("{host}.log"))).unwrap_or_default()
}

/// Wait for both supervisors of a split graph to finish, and their logs.
fn finish_hosts(
    s: &Scratch,
    robot: &mut Child,
    gpu: &mut Child,
    robot_secs: u64,
) -> (String, String) {
    let st = wait_for(robot, Duration::from_secs(robot_secs));
    let sg = wait_for(gpu, Duration::from_secs(30));
    let (la, lb) = (host_log(s, "robot"), host_log(s, "gpu"));
    assert!(st.success() && sg.success(), "robot:\n{la}\ngpu:\n{lb}");
    (la, lb)
}

/// Host robot's `src` (synth) feeding host gpu's `sink` (verifying payloads, reporting to
/// sink.json), both hosts on the Zenoh config file `config`, the robot serving on `endpoint`.
fn src_to_remote_sink(
    s: &Scratch,
    endpoint: &str,
    config: &str,
    synth: &str,
    tensor: &str,
) -> std::path::PathBuf {
    s.graph(&format!(
        r#"
[graph]
name = "{{name}}"
default_host = "robot"

[hosts.robot]
endpoint = "{endpoint}"
zenoh_config = "{config}"
[hosts.gpu]
zenoh_config = "{config}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ {synth} }}
[node.outputs.tensor]
{tensor}

[[node]]
id = "sink"
host = "gpu"
exec = "gradeflow-sink"
params = {{ verify = true, report = "{{dir}}/sink.json" }}
inputs = {{ x = "src/tensor" }}
"#
    ))
}

#[test]
fn a_graph_split_across_two_supervisors_moves_every_frame_both_ways() {
    let _serial = serial();
    let s = Scratch::new("split");
    let (pa, pb) = (free_port(), free_port());
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"
default_host = "robot"

[hosts.robot]
endpoint = "tcp/127.0.0.1:{pa}"
[hosts.gpu]
endpoint = "tcp/127.0.0.1:{pb}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = 400.0, dtype = "u8", shape = [64, 1024] }}
[node.outputs.tensor]
dtype = "u8"
shape = [64, 1024]

[[node]]
id = "heavy"
host = "gpu"
exec = "gradeflow-passthrough"
inputs = {{ in = "src/tensor" }}
[node.outputs.out]
dtype = "u8"
shape = [64, 1024]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = {{ verify = true, report = "{{dir}}/sink.json" }}
inputs = {{ back = "heavy/out" }}
"#
    ));
    let mut gpu = start_host(&s, &graph, "gpu", &[]);
    let mut robot = start_host(&s, &graph, "robot", &["--frames", "1000"]);
    let (la, lb) = finish_hosts(&s, &mut robot, &mut gpu, 90);
    let report = s.json("sink.json");
    let back = &report["inputs"]["back"];
    assert_eq!(back["frames"], 1000, "{report}\n{la}\n{lb}");
    assert_eq!(back["gaps"], 0);
    assert_eq!(back["corrupt"], 0, "payloads survive both hops");
    for (host, ids) in [
        ("robot", &["src", "sink", "@export", "@import"][..]),
        ("gpu", &["heavy", "@export", "@import"][..]),
    ] {
        let summary = s.json(&format!("{host}.json"));
        for id in ids {
            assert_eq!(node(&summary, id)["dropped"], 0, "{host}/{id}: {summary}");
        }
        assert!(
            node(&summary, "src").is_null() || host == "robot",
            "src runs on robot only"
        );
    }
    let gpu_summary = s.json("gpu.json");
    assert_eq!(node(&gpu_summary, "heavy")["frames"], 1000, "{gpu_summary}");
    assert_eq!(
        node(&gpu_summary, "@import")["frames"],
        1000,
        "{gpu_summary}"
    );
}

/// Two exported ports, `short` ending after 100 frames and `long` running on: the remote
/// consumer of `short` finishes while `long` still runs.
#[test]
fn a_port_that_ends_early_ends_on_the_remote_host_while_the_others_run_on() {
    let _serial = serial();
    let s = Scratch::new("early_end");
    let pa = free_port();
    let source = |id: &str, frames: u32| {
        format!(
            r#"
[[node]]
id = "{id}"
exec = "gradeflow-synth"
params = {{ rate_hz = 200.0, dtype = "f32", shape = [16], frames = {frames} }}
[node.outputs.tensor]
dtype = "f32"
shape = [16]

[[node]]
id = "sink_{id}"
host = "gpu"
exec = "gradeflow-sink"
params = {{ verify = true, report = "{{dir}}/{id}.json" }}
inputs = {{ x = "{id}/tensor" }}
"#
        )
    };
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"
default_host = "robot"

[hosts.robot]
endpoint = "tcp/127.0.0.1:{pa}"
[hosts.gpu]
{}{}"#,
        source("short", 100),
        source("long", 2400)
    ));
    let mut gpu = start_host(&s, &graph, "gpu", &[]);
    let mut robot = start_host(&s, &graph, "robot", &[]);
    let report = |id: &str| {
        std::fs::read_to_string(s.path(&format!("{id}.json")))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    };
    // `short` ends half a second after the first frame, `long` 12 s after it.
    let short = eventually(
        Duration::from_secs(8),
        "the consumer of short to finish",
        || report("short"),
    );
    assert!(
        report("long").is_none() && robot.try_wait().unwrap().is_none(),
        "short's consumer must finish while long still runs"
    );
    assert_eq!(short["inputs"]["x"]["frames"], 100, "{short}");
    let (la, lb) = finish_hosts(&s, &mut robot, &mut gpu, 60);
    let long = report("long").unwrap();
    assert_eq!(long["inputs"]["x"]["frames"], 2400, "{long}\n{la}\n{lb}");
}

#[test]
fn losing_the_remote_host_never_stops_the_local_graph() {
    let _serial = serial();
    let s = Scratch::new("remote-loss");
    let pa = free_port();
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"
default_host = "robot"

[hosts.robot]
endpoint = "tcp/127.0.0.1:{pa}"
[hosts.viewer]

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = 100.0, dtype = "f32", shape = [16] }}
[node.outputs.tensor]
dtype = "f32"
shape = [16]

[[node]]
id = "local"
exec = "gradeflow-sink"
params = {{ report = "{{dir}}/local.json" }}
inputs = {{ x = "src/tensor" }}

[[node]]
id = "remote"
host = "viewer"
exec = "gradeflow-sink"
inputs = {{ x = "src/tensor" }}
"#
    ));
    let mut viewer = start_host(&s, &graph, "viewer", &[]);
    let mut robot = start_host(&s, &graph, "robot", &["--frames", "600"]);
    // Let frames flow to the viewer, then take it away hard.
    eventually(Duration::from_secs(30), "frames on the viewer host", || {
        node_pid(viewer.id(), "remote").and_then(|pid| {
            let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
            status.contains("State").then_some(())
        })
    });
    std::thread::sleep(Duration::from_secs(2));
    for id in ["remote", "@import"] {
        if let Some(pid) = node_pid(viewer.id(), id) {
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        }
    }
    let _ = viewer.kill();
    let _ = viewer.wait();
    let st = wait_for(&mut robot, Duration::from_secs(60));
    let log = host_log(&s, "robot");
    assert!(st.success(), "{log}");
    let local = s.json("local.json");
    assert_eq!(local["inputs"]["x"]["frames"], 600, "{local}\n{log}");
    assert_eq!(local["inputs"]["x"]["gaps"], 0);
    let summary = s.json("robot.json");
    let export = node(&summary, "@export");
    assert!(
        export["dropped_remote"].as_u64().unwrap() > 0,
        "frames the viewer no longer took are counted: {summary}"
    );
}

fn wire_message(frame_id: u64, values: usize) -> Vec<u8> {
    let mut h = TensorHeader::new(DType::F32, &[values as u64]).unwrap();
    h.frame_id = frame_id;
    h.seq = frame_id;
    h.acq_time_ns = gradeflow_core::tensor::now_ns();
    let mut out = vec![];
    gradeflow_core::wire::encode(&h, &vec![0u8; values * 4], &mut out);
    out
}

/// A test session: `user` logs in with these credentials, `None` presents none. Clients,
/// because a peer connected to a peer is not routed further, while a client is: a client
/// is the way in for anyone who reaches an endpoint. `Err` when it cannot connect.
fn client(connect: &str, user: Option<(&str, &str)>) -> Result<zenoh::Session, String> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""client""#).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c.insert_json5("connect/endpoints", &format!(r#"["{connect}"]"#))
        .unwrap();
    c.insert_json5("connect/timeout_ms", "3000").unwrap();
    c.insert_json5("connect/exit_on_failure", "true").unwrap();
    if let Some((u, p)) = user {
        c.insert_json5("transport/auth/usrpwd/user", &format!("{u:?}"))
            .unwrap();
        c.insert_json5("transport/auth/usrpwd/password", &format!("{p:?}"))
            .unwrap();
    }
    zenoh::open(c).wait().map_err(|e| e.to_string())
}

#[test]
fn a_secured_link_refuses_strangers_and_read_only_peers_cannot_inject_frames() {
    let _serial = serial();
    let s = Scratch::new("acl");
    let pa = free_port();
    let root = repo_root();
    let template = std::fs::read_to_string(root.join("zenoh/secure-tcp.json5")).unwrap();
    let users = s.path("users.txt");
    std::fs::copy(root.join("zenoh/users.txt.example"), &users).unwrap();
    let text = template
        .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{pa}"))
        .replace("zenoh/users.txt", users.to_str().unwrap());
    std::fs::write(s.path("secure.json5"), text).unwrap();
    let graph = src_to_remote_sink(
        &s,
        &format!("tcp/127.0.0.1:{pa}"),
        "secure.json5",
        r#"rate_hz = 20.0, dtype = "f32", shape = [16]"#,
        "dtype = \"f32\"\nshape = [16]",
    );
    let mut gpu = start_host(&s, &graph, "gpu", &[]);
    let mut robot = start_host(&s, &graph, "robot", &["--frames", "160"]);
    let key = format!("gradeflow/{}/src/tensor", s.name);
    let endpoint = format!("tcp/127.0.0.1:{pa}");
    eventually(
        Duration::from_secs(20),
        "the robot's link to listen",
        || std::net::TcpStream::connect(("127.0.0.1", pa)).ok(),
    );
    // Refused at connection: no credentials, or a wrong password.
    for user in [None, Some(("monitor", "guessed"))] {
        assert!(client(&endpoint, user).is_err(), "{user:?} must be refused");
    }
    // A viewer logs in and may read, but its puts on the very key the link carries are
    // dropped by the access control; the graph's own user is routed the same way, which
    // shows the path the viewer's frames would take is open.
    let viewer = client(&endpoint, Some(("monitor", "change-me-monitor"))).unwrap();
    let trusted = client(&endpoint, Some(("graph", "change-me-graph"))).unwrap();
    let sub = viewer.declare_subscriber(&key).wait().unwrap();
    assert!(
        sub.recv_timeout(Duration::from_secs(10)).unwrap().is_some(),
        "a viewer receives data"
    );
    for f in 0..20 {
        viewer
            .put(&key, wire_message(1_000_000 + f, 16))
            .wait()
            .unwrap();
        trusted
            .put(&key, wire_message(2_000_000 + f, 16))
            .wait()
            .unwrap();
        // Malformed messages from a trusted peer that does not share the graph file: bytes
        // that are no message, a u8 tensor for the f32 port, an f32 tensor of the wrong
        // shape. Each is refused by the importing host and counted there.
        let wrong_dtype = {
            let mut h = TensorHeader::new(DType::U8, &[16]).unwrap();
            h.seq = 3_000_000 + f;
            let mut out = vec![];
            gradeflow_core::wire::encode(&h, &[0u8; 16], &mut out);
            out
        };
        for bad in [vec![0xAB; 40], wrong_dtype, wire_message(4_000_000 + f, 8)] {
            trusted.put(&key, bad).wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let (_, lb) = finish_hosts(&s, &mut robot, &mut gpu, 60);
    let report = s.json("sink.json");
    let x = &report["inputs"]["x"];
    // 160 real frames and the 20 from user "graph" (their zero payload fails the pattern
    // check); any of the viewer's would add 20 more frames and 20 more corrupt ones.
    assert_eq!(x["frames"], 180, "{report}\n{lb}");
    assert_eq!(x["corrupt"], 20, "{report}");
    assert!(x["last_frame"].as_u64().unwrap() >= 2_000_000, "{report}");
    let import = node(&s.json("gpu.json"), "@import").clone();
    assert_eq!(import["dropped_malformed"], 60, "{import}\n{lb}");
    assert!(lb.contains("malformed message"), "{lb}");
}

#[test]
fn the_monitor_sees_status_metrics_and_previews_and_leaving_never_disturbs_the_graph() {
    let _serial = serial();
    let s = Scratch::new("monitor");
    let port = free_port();
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "camera"
exec = "gradeflow-camera"
params = {{ mode = "sim", building = 1000, rate_hz = 10.0 }}
[node.outputs.rgb]
dtype = "u8"
shape = [128, 256, 3]
[node.outputs.depth]
dtype = "f32"
shape = [128, 256]
[node.outputs.intrinsics]
dtype = "f32"
shape = [4]
[node.outputs.smoke]
dtype = "f32"
shape = [3]

[[node]]
id = "metrics"
exec = "gradeflow-metrics"
[node.inputs]
depth = "camera/depth"
intrinsics = "camera/intrinsics"
smoke = "camera/smoke"
oracle = "camera/depth"
[node.outputs.metrics]
dtype = "u8"
shape = ["N"]
max_bytes = 65536

[[node]]
id = "bridge"
exec = "gradeflow-bridge"
params = {{ listen = ["tcp/127.0.0.1:{port}"], max_hz = {{ preview = 5.0 }} }}
[node.inputs]
depth = {{ from = "camera/depth", queue = 1, overflow = "latest" }}
metrics = {{ from = "metrics/metrics", queue = 1, overflow = "latest" }}
"#
    ));
    let mut run = start_run(&s, &graph, &["--frames", "200"]);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let monitor = |args: &[&str]| {
        let log = std::fs::File::create(s.path("monitor.log")).unwrap();
        Command::new(bin("gradeflow"))
            .arg("monitor")
            .arg(&s.name)
            .args(["--connect", &endpoint])
            .args(args)
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap()
    };
    // A first monitor is killed mid-stream; the graph must not notice.
    let mut first = monitor(&["--save", s.path("first").to_str().unwrap()]);
    std::thread::sleep(Duration::from_secs(3));
    first.kill().unwrap();
    first.wait().unwrap();
    let preview_dir = s.path("previews");
    let mut second = monitor(&[
        "--save",
        preview_dir.to_str().unwrap(),
        "--duration",
        "4s",
        "--json",
        s.path("monitor.json").to_str().unwrap(),
    ]);
    let st = wait_for(&mut second, Duration::from_secs(30));
    let mlog = std::fs::read_to_string(s.path("monitor.log")).unwrap_or_default();
    assert!(st.success(), "{mlog}");
    let seen = s.json("monitor.json");
    let status = &seen["status"][""]["nodes"];
    for id in ["camera", "metrics", "bridge"] {
        assert_eq!(status[id]["alive"], true, "{id}: {seen}");
    }
    assert!(status["camera"]["hz"].as_f64().unwrap() > 5.0, "{seen}");
    let doc = &seen["metrics"]["metrics/metrics"];
    let mae = doc["running"]["oracle"]["all"]["metrics"]["MAE"]["median"].as_f64();
    assert_eq!(mae, Some(0.0), "the oracle scores perfectly: {seen}");
    // One previewed port at 10 Hz, limited to 5 Hz, watched for about 4 s.
    let previews = seen["previews_saved"].as_u64().unwrap();
    assert!(
        (5..=26).contains(&previews),
        "rate-limited previews: {seen}"
    );
    let png = std::fs::read(preview_dir.join("camera_depth.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(
        mlog.contains("camera"),
        "the terminal view lists the nodes: {mlog}"
    );

    let st = wait_for(&mut run, Duration::from_secs(60));
    let log = log(&s);
    assert!(st.success(), "{log}");
    let summary = s.json("summary.json");
    for id in ["camera", "metrics"] {
        assert_eq!(node(&summary, id)["frames"], 200, "{id}: {summary}");
        assert_eq!(node(&summary, id)["dropped"], 0, "{id}: {summary}");
    }
}

/// A CA and one certificate for `localhost` signed by it (server and client use), as PEM.
fn tls_files(s: &Scratch) {
    use rcgen::{
        BasicConstraints, CertificateParams, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
        KeyUsagePurpose,
    };
    let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_key = KeyPair::generate().unwrap();
    let ca_cert = ca.self_signed(&ca_key).unwrap();
    let issuer = Issuer::new(ca, ca_key);
    let mut leaf = CertificateParams::new(vec!["localhost".to_string()]).unwrap();
    leaf.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let leaf_key = KeyPair::generate().unwrap();
    let leaf_cert = leaf.signed_by(&leaf_key, &issuer).unwrap();
    std::fs::write(s.path("ca.pem"), ca_cert.pem()).unwrap();
    std::fs::write(s.path("node.pem"), leaf_cert.pem()).unwrap();
    std::fs::write(s.path("node.key"), leaf_key.serialize_pem()).unwrap();
}

#[test]
fn the_tls_template_carries_a_split_graph_and_refuses_peers_without_a_certificate() {
    let _serial = serial();
    let s = Scratch::new("tls");
    tls_files(&s);
    let pa = free_port();
    let root = repo_root();
    let users = s.path("users.txt");
    std::fs::copy(root.join("zenoh/users.txt.example"), &users).unwrap();
    let dir = s.dir.path().display().to_string();
    let text = std::fs::read_to_string(root.join("zenoh/secure-tls.json5"))
        .unwrap()
        .replace("tls/localhost:7447", &format!("tls/localhost:{pa}"))
        .replace("zenoh/users.txt", users.to_str().unwrap())
        .replace("zenoh/tls/ca.pem", &format!("{dir}/ca.pem"))
        .replace("zenoh/tls/server.pem", &format!("{dir}/node.pem"))
        .replace("zenoh/tls/client.pem", &format!("{dir}/node.pem"))
        .replace("zenoh/tls/server.key", &format!("{dir}/node.key"))
        .replace("zenoh/tls/client.key", &format!("{dir}/node.key"));
    std::fs::write(s.path("tls.json5"), text).unwrap();
    let graph = src_to_remote_sink(
        &s,
        &format!("tls/localhost:{pa}"),
        "tls.json5",
        r#"rate_hz = 50.0, dtype = "u8", shape = [4096]"#,
        "dtype = \"u8\"\nshape = [4096]",
    );
    let mut gpu = start_host(&s, &graph, "gpu", &[]);
    let mut robot = start_host(&s, &graph, "robot", &["--frames", "200"]);
    eventually(
        Duration::from_secs(20),
        "the robot's link to listen",
        || std::net::TcpStream::connect(("127.0.0.1", pa)).ok(),
    );
    // Plain TCP to a TLS endpoint, and TLS with the CA but no client certificate (mTLS on).
    assert!(
        client(
            &format!("tcp/127.0.0.1:{pa}"),
            Some(("graph", "change-me-graph"))
        )
        .is_err()
    );
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""client""#).unwrap();
    c.insert_json5("connect/endpoints", &format!(r#"["tls/localhost:{pa}"]"#))
        .unwrap();
    c.insert_json5("connect/timeout_ms", "3000").unwrap();
    c.insert_json5("connect/exit_on_failure", "true").unwrap();
    c.insert_json5(
        "transport/link/tls/root_ca_certificate",
        &format!("{:?}", format!("{dir}/ca.pem")),
    )
    .unwrap();
    c.insert_json5("transport/auth/usrpwd/user", r#""graph""#)
        .unwrap();
    c.insert_json5("transport/auth/usrpwd/password", r#""change-me-graph""#)
        .unwrap();
    assert!(
        zenoh::open(c).wait().is_err(),
        "mTLS refuses a peer without a certificate"
    );

    let (la, lb) = finish_hosts(&s, &mut robot, &mut gpu, 60);
    let report = s.json("sink.json");
    assert_eq!(report["inputs"]["x"]["frames"], 200, "{report}\n{la}\n{lb}");
    assert_eq!(report["inputs"]["x"]["corrupt"], 0);
}

#[test]
fn a_bridge_refuses_a_rate_limit_for_a_key_it_does_not_publish() {
    let _serial = serial();
    let s = Scratch::new("bad-hz");
    let port = free_port();
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = {{ rate_hz = 10.0, dtype = "f32", shape = [4, 4] }}
[node.outputs.tensor]
dtype = "f32"
shape = [4, 4]

[[node]]
id = "bridge"
exec = "gradeflow-bridge"
params = {{ listen = ["tcp/127.0.0.1:{port}"], max_hz = {{ "src/tensr/preview" = 1.0 }} }}
inputs = {{ x = {{ from = "src/tensor", queue = 1, overflow = "latest" }} }}
"#
    ));
    let mut run = start_run(&s, &graph, &["--frames", "5"]);
    let status = wait_for(&mut run, Duration::from_secs(30));
    let log = log(&s);
    assert!(!status.success(), "{log}");
    assert!(
        log.contains(r#"param "max_hz": "src/tensr/preview" is neither a format"#),
        "{log}"
    );
}
