//! Recording and replaying real graphs: `gradeflow record`, `gradeflow replay` and
//! `gradeflow compare` on the default front-end graph, with real node processes.

use gradeflow_mcap::reader::{Item, RecordingReader};
use gradeflow_tests::*;
use std::process::{Command, Stdio};

fn gradeflow(s: &Scratch, args: &[&str]) -> std::process::Output {
    let log = s.path("cmd.log");
    let out = Command::new(bin("gradeflow"))
        .args(args)
        .current_dir(s.dir.path())
        .stdin(Stdio::null())
        .output()
        .expect("start gradeflow");
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::write(&log, &text).expect("write log");
    out
}

fn text(out: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Every tensor of `port` in a recording: (frame id, payload).
fn frames(path: &std::path::Path, port: &str) -> Vec<(u64, Vec<u8>)> {
    let mut r = RecordingReader::open(path).unwrap();
    let mut out = vec![];
    while let Some(m) = r.next_message().unwrap() {
        if m.channel.topic == port {
            let (h, p) = m.tensor().unwrap();
            out.push((h.frame_id, p.to_vec()));
        }
    }
    assert_eq!(r.truncated(), None, "{}", path.display());
    out
}

#[test]
fn replaying_the_default_graphs_sensors_reproduces_its_outputs_bit_exactly() {
    let _serial = serial();
    let s = Scratch::new("record");
    let graph = s.graph(&default_graph());
    let graph = graph.to_str().unwrap();
    // The learned nodes run on tract, deterministic on one machine: bit-exact as well.
    let topics = "radar/raw,camera/rgb,camera/depth,camera/intrinsics,camera/smoke,fft/spectrum,\
                  cfar/depth,radar_depth/depth,rgb_guidance/features,diffusion/depth";

    let rec = gradeflow(
        &s,
        &[
            "record",
            graph,
            "--topics",
            topics,
            "-o",
            "rec.mcap",
            "--report",
            "report.json",
            "--frames",
            "8",
            "--status-every",
            "0",
        ],
    );
    assert!(rec.status.success(), "{}", text(&rec));
    let report = s.json("report.json");
    assert_eq!(report["lost"], 0, "{report}");
    assert!(report["messages"].as_u64().unwrap() >= 10 * 8, "{report}");
    for port in topics.split(',') {
        assert_eq!(report["topics"][port]["written"], 8, "{port}: {report}");
    }
    // The recording carries its graph and Foxglove views of the images.
    let mut r = RecordingReader::open(&s.path("rec.mcap")).unwrap();
    let mut graph_attached = false;
    while let Some(item) = r.next_item().unwrap() {
        if let Item::Attachment { name, data } = item {
            // The graph as recorded, without the recorder (a replay must not record over it).
            let g: toml::Table = String::from_utf8(data).unwrap().parse().unwrap();
            let ids: Vec<&str> = g["node"]
                .as_array()
                .unwrap()
                .iter()
                .map(|n| n["id"].as_str().unwrap())
                .collect();
            assert_eq!(
                ids,
                [
                    "radar",
                    "camera",
                    "fft",
                    "cfar",
                    "radar_depth",
                    "rgb_guidance",
                    "diffusion",
                    "metrics"
                ]
            );
            graph_attached |= name == "graph.toml";
        }
    }
    assert!(graph_attached);
    let topics_seen: Vec<String> = r.channels().map(|c| c.topic.clone()).collect();
    for t in [
        "/camera/rgb/image",
        "/camera/depth/image",
        "/cfar/depth/image",
        "/camera/smoke/json",
    ] {
        assert!(
            topics_seen.iter().any(|x| x == t),
            "{t} missing: {topics_seen:?}"
        );
    }

    // Replay the sensors as fast as the graph takes them; fft and cfar run again.
    let rep = gradeflow(
        &s,
        &[
            "replay",
            "rec.mcap",
            "--speed",
            "0",
            "--record",
            "replayed.mcap",
            "--status-every",
            "0",
        ],
    );
    assert!(rep.status.success(), "{}", text(&rep));
    assert!(
        text(&rep).contains("replaying radar, camera"),
        "{}",
        text(&rep)
    );
    for port in topics.split(',') {
        let a = frames(&s.path("rec.mcap"), port);
        let b = frames(&s.path("replayed.mcap"), port);
        assert_eq!(a.len(), 8, "{port}");
        assert_eq!(
            a.iter().map(|f| f.0).collect::<Vec<_>>(),
            b.iter().map(|f| f.0).collect::<Vec<_>>(),
            "{port}: frame ids"
        );
        assert!(a == b, "{port}: replayed payloads differ");
    }
    let cmp = gradeflow(
        &s,
        &["compare", "rec.mcap", "replayed.mcap", "--json", "cmp.json"],
    );
    assert!(cmp.status.success(), "{}", text(&cmp));
    let c = s.json("cmp.json");
    assert_eq!(c["cfar/depth"]["identical"], 8, "{c}");
    assert_eq!(c["fft/spectrum"]["identical"], 8, "{c}");
}

#[test]
fn a_replay_of_a_cut_off_recording_plays_what_is_there() {
    let _serial = serial();
    let s = Scratch::new("cutoff");
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 500.0, dtype = "f32", shape = [32, 32] }
[node.outputs.tensor]
dtype = "f32"
shape = [32, 32]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { verify = true, report = "{dir}/sink.json" }
inputs = { x = "src/tensor" }
"#,
    );
    let graph = graph.to_str().unwrap();
    let rec = gradeflow(
        &s,
        &[
            "record",
            graph,
            "--topics",
            "src/tensor",
            "-o",
            "rec.mcap",
            "--frames",
            "40",
            "--status-every",
            "0",
        ],
    );
    assert!(rec.status.success(), "{}", text(&rec));
    // Cut the file in the middle of a message, as a crash would leave it.
    let bytes = std::fs::read(s.path("rec.mcap")).unwrap();
    std::fs::write(s.path("cut.mcap"), &bytes[..bytes.len() / 2 + 7]).unwrap();
    let mut r = RecordingReader::open(&s.path("cut.mcap")).unwrap();
    let mut n = 0;
    while r.next_message().unwrap().is_some() {
        n += 1;
    }
    assert!(r.truncated().is_some());
    let tensors = frames_lenient(&s.path("cut.mcap"));
    assert!(
        tensors > 5 && tensors < 40,
        "{tensors} of 40 tensors before the cut ({n} messages)"
    );

    let rep = gradeflow(
        &s,
        &[
            "replay",
            "cut.mcap",
            "--graph",
            graph,
            "--speed",
            "0",
            "--status-every",
            "0",
        ],
    );
    assert!(rep.status.success(), "{}", text(&rep));
    assert!(
        text(&rep).contains("interrupted recording"),
        "{}",
        text(&rep)
    );
    let sink = s.json("sink.json");
    assert_eq!(sink["inputs"]["x"]["frames"], tensors, "{sink}");
    assert_eq!(sink["inputs"]["x"]["corrupt"], 0, "{sink}");
}

fn frames_lenient(path: &std::path::Path) -> u64 {
    let mut r = RecordingReader::open(path).unwrap();
    let mut n = 0;
    while let Some(m) = r.next_message().unwrap() {
        n += u64::from(m.channel.is_tensor());
    }
    n
}

const SYNTH: &str = r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 50.0, dtype = "u8", shape = [64] }
[node.outputs.tensor]
dtype = "u8"
shape = [64]

[[node]]
id = "sink"
exec = "gradeflow-sink"
params = { report = "{dir}/sink.json" }
inputs = { x = "src/tensor" }
"#;

#[test]
fn replay_loops_keeps_the_recorded_pace_and_steps() {
    let _serial = serial();
    let s = Scratch::new("pace");
    let graph = s.graph(SYNTH);
    let graph = graph.to_str().unwrap();
    let quiet = ["--status-every", "0"];
    let rec = gradeflow(
        &s,
        &[
            &["record", graph, "-o", "rec.mcap", "--frames", "10"][..],
            &quiet,
        ]
        .concat(),
    );
    assert!(rec.status.success(), "{}", text(&rec));

    // Looping: frame ids keep counting across passes.
    let rep = gradeflow(
        &s,
        &[
            &[
                "replay", "rec.mcap", "--graph", graph, "--loop", "--speed", "0", "--frames", "25",
            ][..],
            &quiet,
        ]
        .concat(),
    );
    assert!(rep.status.success(), "{}", text(&rep));
    let x = &s.json("sink.json")["inputs"]["x"];
    assert_eq!(
        (
            x["frames"].as_u64(),
            x["first_frame"].as_u64(),
            x["last_frame"].as_u64()
        ),
        (Some(25), Some(0), Some(24)),
        "{x}"
    );
    assert_eq!(x["gaps"], 0, "{x}");

    // Half speed: 10 frames recorded at 50 Hz replay at 25 Hz.
    let rep = gradeflow(
        &s,
        &[
            &[
                "replay",
                "rec.mcap",
                "--graph",
                graph,
                "--speed",
                "0.5",
                "--summary",
                "summary.json",
            ][..],
            &quiet,
        ]
        .concat(),
    );
    assert!(rep.status.success(), "{}", text(&rep));
    let hz = s.json("summary.json")["nodes"]["src"]["hz"]
        .as_f64()
        .unwrap();
    assert!((18.0..30.0).contains(&hz), "replayed at {hz} Hz");

    // Stepping: one frame per line on standard input; the replay ends with the input.
    let mut child = Command::new(bin("gradeflow"))
        .args(["replay", "rec.mcap", "--graph", graph, "--step"])
        .args(quiet)
        .current_dir(s.dir.path())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(b"\n\n\n").unwrap();
    }
    assert!(wait_for(&mut child, std::time::Duration::from_secs(30)).success());
    let x = &s.json("sink.json")["inputs"]["x"];
    assert_eq!(x["frames"], 3, "{x}");
}

#[test]
fn a_full_disk_ends_the_recording_readable_and_counts_what_was_lost() {
    let _serial = serial();
    let s = Scratch::new("fulldisk");
    // The recorder runs with a file-size limit, so its writes fail (EFBIG) as on a full
    // disk; only its own process: the graph's shared memory is made of files too.
    let wrapper = s.path("limited-record.sh");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\nulimit -f 3072\ntrap '' XFSZ\nexec {} \"$@\"\n",
            bin("gradeflow-record").display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(
        &wrapper,
        std::os::unix::fs::PermissionsExt::from_mode(0o755),
    )
    .unwrap();
    let graph = s.graph(
        r#"
[graph]
name = "{name}"

[[node]]
id = "src"
exec = "gradeflow-synth"
params = { rate_hz = 200.0, dtype = "f32", shape = [256, 256] }
[node.outputs.tensor]
dtype = "f32"
shape = [256, 256]

[[node]]
id = "record"
exec = "./limited-record.sh"
contract = false
params = { path = "rec.mcap", report = "report.json", auto_views = false }
inputs = { x = { from = "src/tensor", queue = 8 } }
"#,
    );
    let mut run = start_run(&s, &graph, &["--frames", "40"]);
    let status = wait_for(&mut run, std::time::Duration::from_secs(30));
    let log = log(&s);
    // The run fails, naming the recorder, the file and the cause.
    assert!(!status.success(), "{log}");
    assert!(log.contains("node \"record\" failed"), "{log}");
    assert!(
        log.contains("rec.mcap") && log.contains("File too large"),
        "{log}"
    );
    let report = s.json("report.json");
    let t = &report["topics"]["src/tensor"];
    let written = t["written"].as_u64().unwrap();
    assert_eq!(t["received"], 40, "{report}");
    assert_eq!(written + t["lost_write"].as_u64().unwrap(), 40, "{report}");
    assert!((3..40).contains(&written), "{report}");
    assert_eq!(report["lost"], 40 - written, "{report}");
    // What reached the disk reads back up to its last complete message: the frames the
    // report counts as written, in order.
    // (ulimit -f counts 512-byte blocks in dash, 1024-byte ones in bash.)
    let len = std::fs::metadata(s.path("rec.mcap")).unwrap().len();
    assert!(len == 3072 * 512 || len == 3072 * 1024, "{len} bytes");
    let mut r = RecordingReader::open(&s.path("rec.mcap")).unwrap();
    let mut frames = vec![];
    while let Some(m) = r.next_message().unwrap() {
        frames.push(m.tensor().unwrap().0.frame_id);
    }
    assert!(r.truncated().is_some());
    assert_eq!(frames, (0..written).collect::<Vec<_>>());
}
