//! The recorder and the replay in this process: fed frames are recorded to a file in a
//! temporary directory, read back, and replayed, through `gradeflow_core::testing`.

use gradeflow_core::graph::Graph;
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed};
use gradeflow_mcap::reader::{RecordingReader, recorded_graph};
use gradeflow_mcap::{record, replay};
use std::path::Path;

/// What the recorder's inputs are connected to in a `NodeTest` graph: its producer.
const PRODUCER: &str = "node_producer";

/// Frame `f` of the `depth` input: f32 [2, 3], distinct per frame.
fn depth(f: u64) -> Vec<f32> {
    (0..6).map(|i| f as f32 * 10.0 + i as f32 * 0.5).collect()
}

/// Frame `f` of the `k` input: f32 [4].
fn k(f: u64) -> Vec<f32> {
    vec![100.0 + f as f32, 50.0, 32.0, 16.0]
}

fn meta(f: u64) -> FrameMeta {
    FrameMeta {
        frame_id: 10 + f,
        // 20 ms apart, as a 50 Hz source.
        acq_time_ns: 1_700_000_000_000_000_000 + f * 20_000_000,
        flags: if f == 2 { flags::INCOMPLETE } else { 0 },
    }
}

const FRAMES: u64 = 4;

fn read_report(dir: &Path) -> serde_json::Value {
    let text = std::fs::read(dir.join("report.json")).expect("a report");
    serde_json::from_slice(&text).expect("a JSON report")
}

/// Record `FRAMES` frames of `depth` and `k` to `rec.mcap` in `dir`, with a report.
fn record_to(dir: &Path) -> Result<Run> {
    let mut test = NodeTest::new(record::contract())
        .graph_dir(dir)
        .param("path", "rec.mcap")
        .param("report", "report.json")
        .input("depth", DType::F32, fixed(&[2, 3]))
        .input("k", DType::F32, fixed(&[4]));
    for f in 0..FRAMES {
        test = test
            .feed_slice("depth", meta(f), &[2, 3], &depth(f))
            .feed_slice("k", meta(f), &[4], &k(f));
    }
    test.end("depth").end("k").run(record::run)
}

#[test]
fn every_fed_tensor_is_recorded_bit_exact_under_its_port() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    let mut r = RecordingReader::open(&dir.path().join("rec.mcap")).expect("readable");
    let (mut depths, mut ks, mut views) = (vec![], vec![], vec![]);
    while let Some(m) = r.next_message().expect("a complete file") {
        let topic = m.channel.topic.clone();
        if !m.channel.is_tensor() {
            views.push(topic);
            continue;
        }
        let (h, payload) = m.tensor().expect("a tensor");
        let values: Vec<f32> = payload
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let got = (
            h.frame_id,
            h.acq_time_ns,
            h.flags,
            h.shape().to_vec(),
            values,
        );
        match topic.as_str() {
            "node_producer/depth" => depths.push(got),
            "node_producer/k" => ks.push(got),
            other => panic!("a tensor on {other}"),
        }
    }
    assert!(
        r.truncated().is_none(),
        "a finished recording has its footer"
    );
    for f in 0..FRAMES {
        let m = meta(f);
        let want = |shape: Vec<u64>, v: Vec<f32>| (m.frame_id, m.acq_time_ns, m.flags, shape, v);
        assert_eq!(depths[f as usize], want(vec![2, 3], depth(f)));
        assert_eq!(ks[f as usize], want(vec![4], k(f)));
    }
    assert_eq!((depths.len(), ks.len()), (4, 4));
    // Automatic views: f32 [2, 3] is a depth image, f32 [4] a small tensor shown as JSON.
    assert_eq!(
        views
            .iter()
            .filter(|t| *t == "/node_producer/depth/image")
            .count(),
        4
    );
    assert_eq!(
        views
            .iter()
            .filter(|t| *t == "/node_producer/k/json")
            .count(),
        4
    );
    let channel = r
        .channels()
        .find(|c| c.topic == "node_producer/depth")
        .unwrap();
    assert_eq!(channel.metadata["dtype"], "f32");
    assert_eq!(channel.metadata["shape"], "[2, 3]");
    Ok(())
}

#[test]
fn the_recorded_graph_leaves_the_recorder_out_and_the_report_counts_every_frame() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    let source = recorded_graph(&dir.path().join("rec.mcap"))
        .expect("readable")
        .expect("a graph attachment");
    let graph = Graph::parse(dir.path().join("recorded.toml"), source).expect("a valid graph");
    let ids: Vec<String> = graph.nodes().map(|n| n.id.to_string()).collect();
    assert_eq!(
        ids,
        [PRODUCER],
        "a replay of it must not record over the file"
    );

    let report = read_report(dir.path());
    // 8 tensors and their 8 views.
    assert_eq!(report["messages"], 16, "{report}");
    assert_eq!(report["lost"], 0);
    assert!(report["error"].is_null());
    for topic in ["node_producer/depth", "node_producer/k"] {
        let t = &report["topics"][topic];
        assert_eq!(
            (&t["received"], &t["written"]),
            (&4.into(), &4.into()),
            "{report}"
        );
    }
    Ok(())
}

#[test]
fn a_file_that_cannot_be_written_fails_the_node_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    // A full disk from the first byte: the graph attachment cannot be written. (A disk that
    // fills up mid-recording is `tests/tests/recording.rs`'s, under a file-size limit.)
    let Err(e) = NodeTest::new(record::contract())
        .graph_dir(dir.path())
        .param("path", "/dev/full")
        .input("x", DType::F32, fixed(&[4]))
        .feed_slice("x", meta(0), &[4], &k(0))
        .end("x")
        .run(record::run)
    else {
        panic!("writing to a full disk succeeded");
    };
    assert_eq!(e.kind(), ErrorKind::Io, "{e}");
    let report = e.report().to_string();
    assert!(
        report.contains("/dev/full") && report.contains("No space left"),
        "{report}"
    );
    let Err(e) = NodeTest::new(record::contract())
        .graph_dir(dir.path())
        .param("path", "no/such/dir/rec.mcap")
        .input("x", DType::F32, fixed(&[4]))
        .end("x")
        .run(record::run)
    else {
        panic!("a recording in a missing directory was created");
    };
    assert!(
        e.report().to_string().contains("no/such/dir/rec.mcap"),
        "{}",
        e.report()
    );
}

/// The replay of `rec.mcap` in `dir`, standing in for the recorded producer.
fn replay_of(dir: &Path) -> NodeTest {
    NodeTest::new(replay::contract())
        .graph_dir(dir)
        .param("path", "rec.mcap")
        .param("node", PRODUCER)
        .param("speed", 0.0)
        .output("depth", DType::F32, fixed(&[2, 3]))
        .output("k", DType::F32, fixed(&[4]))
}

#[test]
fn a_replay_publishes_the_recorded_frames_bit_exact() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    let ran = replay_of(dir.path())
        .param("retime", false)
        .run(replay::run)?;
    for (name, values) in [("depth", depth as fn(u64) -> Vec<f32>), ("k", k)] {
        let out = ran.frames(name)?;
        assert_eq!(out.len(), FRAMES as usize, "{name}");
        for (f, frame) in (0..FRAMES).zip(out) {
            // Not retimed: frame id, acquisition time and flags as recorded.
            assert_eq!(frame.meta(), meta(f), "{name}");
            assert_eq!(frame.as_slice::<f32>()?, values(f), "{name}");
        }
        assert!(ran.ended(name)?, "{name}");
    }
    Ok(())
}

#[test]
fn a_retimed_looping_replay_gets_fresh_frame_ids_and_acquisition_times() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    let before = now_ns();
    let ran = replay_of(dir.path())
        .param("loop", true)
        .frame_limit(6)
        .run(replay::run)?;
    let out = ran.frames("depth")?;
    let ids: Vec<u64> = out.iter().map(|f| f.meta().frame_id).collect();
    // The second pass follows the recorded ids 10–13 with 14, 15, …
    assert_eq!(ids, [10, 11, 12, 13, 14, 15]);
    for (i, frame) in out.iter().enumerate() {
        assert_eq!(frame.as_slice::<f32>()?, depth(i as u64 % FRAMES));
        assert!(
            frame.meta().acq_time_ns >= before,
            "retimed to the replay's clock"
        );
    }
    // Flags stay with their frames, pass after pass.
    let incomplete: Vec<u64> = out
        .iter()
        .filter(|f| f.meta().flags & flags::INCOMPLETE != 0)
        .map(|f| f.meta().frame_id)
        .collect();
    assert_eq!(incomplete, [12]);
    Ok(())
}

#[test]
fn a_replay_keeps_the_recorded_pace_times_its_speed() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    // 60 ms of recording at speed 2: the last frame 30 ms after the first.
    let ran = replay_of(dir.path()).param("speed", 2.0).run(replay::run)?;
    // (Fed all at once, the recorder wrote every `depth` before the first `k`: `depth`
    // starts each frame, so it carries the release times.)
    let acq: Vec<u64> = ran
        .frames("depth")?
        .iter()
        .map(|f| f.meta().acq_time_ns)
        .collect();
    let span = acq[3] - acq[0];
    assert!((29_000_000..200_000_000).contains(&span), "{acq:?}");
    Ok(())
}

#[test]
fn each_line_of_the_step_file_releases_one_frame() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    std::fs::write(dir.path().join("step"), "\n\n")?;
    let ran = replay_of(dir.path())
        .param("step", "step")
        .run(replay::run)?;
    let ids: Vec<u64> = ran
        .frames("depth")?
        .iter()
        .map(|f| f.meta().frame_id)
        .collect();
    assert_eq!(
        ids,
        [10, 11],
        "two lines, two frames; the file's end ends the replay"
    );
    Ok(())
}

#[test]
fn outputs_the_recording_cannot_give_are_refused_naming_them() -> Result<()> {
    let dir = tempfile::tempdir()?;
    record_to(dir.path())?;
    let unrecorded = replay_of(dir.path())
        .output("rgb", DType::U8, fixed(&[2, 2, 3]))
        .run(replay::run);
    let Err(Error::Port(message)) = unrecorded else {
        panic!("an unrecorded port replayed");
    };
    assert!(
        message.contains("no recording of node_producer/rgb")
            && message.contains("it holds: node_producer/depth, node_producer/k"),
        "{message}"
    );
    let retyped = replay_of(dir.path())
        .output("k", DType::U16, fixed(&[4]))
        .run(replay::run);
    let Err(Error::Port(message)) = retyped else {
        panic!("an f32 recording replayed as u16");
    };
    assert!(
        message.contains("node_producer/k was recorded as f32, the graph declares u16"),
        "{message}"
    );
    let none = NodeTest::new(replay::contract())
        .graph_dir(dir.path())
        .param("path", "rec.mcap")
        .run(replay::run);
    assert!(
        matches!(&none, Err(Error::Port(m)) if m.contains("declares no outputs")),
        "{:?}",
        none.err().map(|e| e.to_string())
    );
    let missing = replay_of(dir.path())
        .param("path", "gone.mcap")
        .run(replay::run);
    assert!(
        matches!(&missing, Err(e) if e.to_string().contains("params.path")),
        "{:?}",
        missing.err().map(|e| e.to_string())
    );
    Ok(())
}
