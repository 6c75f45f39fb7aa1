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
        log.contains("radar/iq") && log.contains("truncated") && log.contains("grt_indoor"),
        "{log}"
    );

    // A headerless .bin of a frame and a half, read with the outdoor profile: refused,
    // naming the file, its size, the frame size and the profile.
    std::fs::write(s.path("capture.bin"), &iq[..RAW_BYTES * 3 / 2]).unwrap();
    let graph = s.graph(&graph_text.replace(
        "path = \"radar\", loop = true",
        "path = \"capture.bin\", profile = \"rover_outdoor\"",
    ));
    let mut run = start_run(&s, &graph, &["--frames", "5"]);
    assert_eq!(wait_for(&mut run, Duration::from_secs(20)).code(), Some(1));
    let log = self::log(&s);
    for part in [
        "capture.bin",
        &format!("{} bytes", RAW_BYTES * 3 / 2),
        &format!("{RAW_BYTES}-byte frames"),
        "chirp profile rover_outdoor (33.500 MHz/µs",
    ] {
        assert!(log.contains(part), "{part}: {log}");
    }
}

/// A capture graph on `data_port`: the radar node with `params` added, into a sink.
fn capture_graph(s: &Scratch, data_port: u16, params: &str) -> std::path::PathBuf {
    s.graph(&format!(
        r#"
[graph]
name = "{{name}}"

[[node]]
id = "radar"
exec = "gradeflow-radar"
params = {{ mode = "dca1000", bind = "127.0.0.1", data_port = {data_port}, configure = false{params} }}
[node.outputs.raw]
dtype = "c32"
shape = [64, 3, 4, 256]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = {{ report = "{{dir}}/report.json" }}
inputs = {{ raw = "radar/raw" }}
"#
    ))
}

fn start_capture(s: &Scratch, graph: &std::path::Path) -> std::process::Child {
    let run = start_run(s, graph, &[]);
    let sup = run.id();
    eventually(Duration::from_secs(10), "the capture to listen", || {
        (log(s).contains("capturing on") && node_pid(sup, "sink").is_some()).then_some(())
    });
    run
}

/// SIGINT the run and require every node to stop by itself within the grace period.
fn stop(s: &Scratch, mut run: std::process::Child) -> String {
    unsafe { libc::kill(run.id() as i32, libc::SIGINT) };
    assert!(
        wait_for(&mut run, Duration::from_secs(10)).success(),
        "{}",
        log(s)
    );
    let log = log(s);
    assert!(!log.contains("did not stop within"), "{log}");
    assert!(log.contains("capture ended"), "{log}");
    log
}

#[test]
fn live_capture_survives_a_byte_count_jump_a_card_restart_and_hostile_datagrams() {
    let _serial = serial();
    let s = Scratch::new("resync");
    let data_port = free_udp_port();
    let graph = capture_graph(&s, data_port, "");
    let run = start_capture(&s, &graph);
    let frames: Vec<Vec<u8>> = (0..20).map(|i| vec![(i * 7) as u8; RAW_BYTES]).collect();
    let to = format!("127.0.0.1:{data_port}").parse().unwrap();
    let mut fake = FakeDca1000::new(to, Faults::default(), Some(300e6), 5).unwrap();
    let send = |fake: &mut FakeDca1000, f: &[Vec<u8>]| {
        fake.send_frames(f.iter().map(Vec::as_slice)).unwrap();
    };
    send(&mut fake, &frames[..5]);
    // One datagram 2^46 bytes ahead, as the old capture zero-filled for ever.
    let mut p = vec![];
    gradeflow_radar::dca1000::encode_data_packet(9, 1 << 46, &[1; 1456], &mut p);
    fake.send_raw(&p).unwrap();
    send(&mut fake, &frames[5..10]);
    fake.restart();
    send(&mut fake, &frames[10..15]);
    for n in [0, 3, 10, 11, 1466] {
        let mut junk = vec![0xC3u8; n];
        if n > 10 {
            junk[4..10].copy_from_slice(&[0xFF; 6]); // a byte count near 2^48
        }
        fake.send_raw(&junk).unwrap();
    }
    send(&mut fake, &frames[15..]);
    std::thread::sleep(Duration::from_millis(500));
    let log = stop(&s, run);
    let report = s.json("report.json");
    let raw = &report["inputs"]["raw"];
    assert_eq!(raw["frames"], 20, "{report}\n{log}");
    assert_eq!(raw["flagged_incomplete"], 0, "{report}");
    // Frame ids go on by one across the restart: nothing skipped, nothing repeated.
    assert_eq!(
        (raw["first_frame"].as_u64(), raw["last_frame"].as_u64()),
        (Some(0), Some(19))
    );
    assert_eq!(
        (raw["gaps"].as_u64(), raw["repeats"].as_u64()),
        (Some(0), Some(0))
    );
    let warns: Vec<&str> = log.lines().filter(|l| l.contains("WARN")).collect();
    assert!(
        warns.iter().any(|l| l.contains("restarted its stream")),
        "the restart is a WARN: {log}"
    );
    assert!(
        warns.iter().any(|l| l.contains("datagrams discarded")),
        "discarding is a WARN: {log}"
    );
    let end = log.lines().find(|l| l.contains("capture ended")).unwrap();
    for counted in ["restarts: 1", "malformed: 3", "stray: 3", "jumps: 0"] {
        assert!(end.contains(counted), "{counted} in {end}");
    }
}

/// The number after `key` in a logged line.
fn number_after(line: &str, key: &str) -> u64 {
    let at = line.find(key).unwrap_or_else(|| panic!("{key} in {line}"));
    line[at + key.len()..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|d| d.parse().ok())
        .unwrap_or_else(|| panic!("{key} in {line}"))
}

/// Packet loss of the real node at full rate (320 Mb/s, 2.5× what GRT indoor needs), with
/// and without the receive thread, with the receive buffer the node asks for and with
/// Linux's usual default cap (212992 bytes). A measurement, run explicitly:
/// `cargo test --release --workspace --test node -- --ignored --nocapture loss_rate`.
#[test]
#[ignore]
fn loss_rate_of_the_node_with_and_without_the_receive_thread() {
    let _serial = serial();
    let n = 200;
    let frames: Vec<Vec<u8>> = (0..n).map(|i| vec![(i * 5) as u8; RAW_BYTES]).collect();
    println!(
        "| round | receive | buffer asked / granted | frames published | incomplete | bytes lost | dropped |"
    );
    println!("|---|---|---|---|---|---|---|");
    // Rounds take turns, so that a burst of load elsewhere on the machine hits all of them.
    let configs = [
        (16 << 20, false),
        (16 << 20, true),
        (212_992, false),
        (212_992, true),
    ];
    for round in 1..=3 {
        for (recv_buffer, threaded) in configs {
            let s = Scratch::new("loss");
            let data_port = free_udp_port();
            let params = format!(", receive_thread = {threaded}, recv_buffer = {recv_buffer}");
            let graph = capture_graph(&s, data_port, &params);
            let run = start_capture(&s, &graph);
            let to = format!("127.0.0.1:{data_port}").parse().unwrap();
            let mut fake = FakeDca1000::new(to, Faults::default(), Some(320e6), 6).unwrap();
            let sent = fake.send_frames(frames.iter().map(Vec::as_slice)).unwrap();
            std::thread::sleep(Duration::from_millis(500));
            let log = stop(&s, run);
            let report = s.json("report.json");
            let raw = &report["inputs"]["raw"];
            let end = log.lines().find(|l| l.contains("capture ended")).unwrap();
            let start = log.lines().find(|l| l.contains("capturing on")).unwrap();
            let payload = sent.bytes - sent.packets * 10;
            let placed = number_after(end, " bytes: ");
            assert!(placed <= payload, "{end}");
            println!(
                "| {round} | {} | {} / {} KiB | {} of {n} | {} | {:.3} % | {} |",
                if threaded { "thread" } else { "inline" },
                recv_buffer >> 10,
                number_after(start, "receive buffer ") >> 10,
                raw["frames"],
                raw["flagged_incomplete"],
                (payload - placed) as f64 * 100.0 / payload as f64,
                number_after(end, "dropped: "),
            );
        }
    }
}
