//! The radar node in a real graph: live capture from the fake DCA1000, and replay.

use gradeflow_radar::dca1000::fake::{FakeDca1000, Faults, serve_control};
use gradeflow_tests::*;
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

const RAW_BYTES: usize = 64 * 3 * 4 * 512 * 2;

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn live_capture_from_a_faulty_dca1000_flags_every_damaged_frame() {
    let _serial = serial();
    let s = Scratch::new("dca");
    let data_port = free_udp_port();
    let card = UdpSocket::bind("127.0.0.1:0").unwrap();
    let card_port = card.local_addr().unwrap().port();
    let stop = Arc::new(AtomicBool::new(false));
    let control = serve_control(card, stop.clone());
    let graph = s.graph(&format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "radar"
exec = "gradeflow-radar"
params = {{ mode = "dca1000", bind = "127.0.0.1", data_port = {data_port}, fpga = "127.0.0.1", config_port = {card_port}, host_config_port = 0 }}
[node.outputs.raw]
dtype = "c32"
shape = [64, 3, 4, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = {{ report = "{{dir}}/report.json" }}
inputs = {{ raw = "radar/raw" }}
"#
    ));
    let mut run = start_run(&s, &graph, &[]);
    let sup = run.id();
    eventually(
        Duration::from_secs(10),
        "the capture to be configured",
        || {
            (log(&s).contains("configured and recording") && node_pid(sup, "sink").is_some())
                .then_some(())
        },
    );
    let frames: Vec<Vec<u8>> = (0..25).map(|i| vec![(i * 3) as u8; RAW_BYTES]).collect();
    // ~540 packets a frame: about half the frames lose something.
    let faults = Faults {
        loss: 0.0004,
        reorder: 0.0004,
        duplicate: 0.01,
        truncate: 0.0004,
    };
    let mut fake = FakeDca1000::new(
        format!("127.0.0.1:{data_port}").parse().unwrap(),
        faults,
        Some(300e6),
        3,
    )
    .unwrap();
    let sent = fake.send_frames(frames.iter().map(Vec::as_slice)).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(sup as i32, libc::SIGINT) };
    assert!(
        wait_for(&mut run, Duration::from_secs(10)).success(),
        "{}",
        log(&s)
    );
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    assert_eq!(
        &control.join().unwrap()[..4],
        &[0x09, 0x03, 0x0B, 0x05],
        "start-up sequence"
    );
    let report = s.json("report.json");
    let raw = &report["inputs"]["raw"];
    // A frame is emitted when its last byte arrives (or is known lost), so all 25 are.
    assert_eq!(raw["frames"].as_u64().unwrap(), 25, "{report}");
    assert!(
        !sent.damaged_frames.is_empty() && sent.damaged_frames.len() < 25,
        "{:?}",
        sent.damaged_frames
    );
    let damaged_delivered = sent.damaged_frames.len() as u64;
    assert_eq!(
        raw["flagged_incomplete"].as_u64().unwrap(),
        damaged_delivered,
        "{report} {:?}",
        sent.damaged_frames
    );
    assert!(
        log(&s).contains("out_of_order"),
        "capture statistics are logged: {}",
        log(&s)
    );
}

#[test]
fn replay_of_a_recorded_session_and_a_truncated_one() {
    let _serial = serial();
    let s = Scratch::new("replay");
    let dir = s.path("radar");
    std::fs::create_dir(&dir).unwrap();
    let frames = 6;
    let iq: Vec<u8> = (0..RAW_BYTES * frames).map(|i| (i % 7) as u8).collect();
    std::fs::write(dir.join("iq"), &iq).unwrap();
    let ts: Vec<u8> = (0..frames)
        .flat_map(|i| (1.7e9 + i as f64 * 0.05).to_le_bytes())
        .collect();
    std::fs::write(dir.join("ts"), ts).unwrap();
    std::fs::write(dir.join("valid"), [1, 1, 0, 1, 1, 1]).unwrap();
    std::fs::write(
        dir.join("meta.json"),
        r#"{"iq": {"format": "raw", "type": "i2", "shape": [64, 3, 4, 512]}, "ts": {"format": "raw", "type": "f8", "shape": []}}"#,
    )
    .unwrap();
    let graph_text = r#"
[graph]
name = "{name}"

[[node]]
id = "radar"
exec = "gradeflow-radar"
params = { mode = "replay", path = "radar", loop = true }
[node.outputs.raw]
dtype = "c32"
shape = [64, 3, 4, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { report = "{dir}/report.json" }
inputs = { raw = "radar/raw" }
"#;
    let graph = s.graph(graph_text);
    let mut run = start_run(&s, &graph, &["--frames", "15"]);
    assert!(
        wait_for(&mut run, Duration::from_secs(20)).success(),
        "{}",
        log(&s)
    );
    let report = s.json("report.json");
    assert_eq!(report["inputs"]["raw"]["frames"], 15, "looped: {report}");
    assert_eq!(
        report["inputs"]["raw"]["flagged_incomplete"], 3,
        "frame 2 of each pass is invalid: {report}"
    );
    let summary = s.json("summary.json");
    let hz = summary["nodes"]["radar"]["hz"].as_f64().unwrap();
    assert!(
        (15.0..25.0).contains(&hz),
        "recorded speed is 20 Hz, replayed at {hz}"
    );

    std::fs::write(dir.join("iq"), &iq[..iq.len() - 100]).unwrap();
    let mut run = start_run(&s, &graph, &["--frames", "5"]);
    let status = wait_for(&mut run, Duration::from_secs(20));
    assert_eq!(status.code(), Some(1));
    let log = log(&s);
    assert!(
        log.contains("radar/iq") && log.contains("truncated"),
        "{log}"
    );
}
