//! The node's body in this process, fed frames through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_sink::{contract, run};
use serde_json::Value;

fn meta(frame_id: u64, flags: u32) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 0,
        flags,
    }
}

/// A 16-byte payload in `gradeflow-synth`'s pattern: the frame id, then a fill byte.
fn synth(frame_id: u64) -> Vec<u8> {
    let mut bytes = frame_id.to_le_bytes().to_vec();
    bytes.resize(16, (frame_id % 251) as u8);
    bytes
}

/// Run the sink on `test` with a report file, and read the report back.
fn report(test: NodeTest) -> Result<Value> {
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("report.json");
    test.param("report", path.to_str().expect("a UTF-8 temp path"))
        .run(run)?;
    let text = std::fs::read_to_string(&path)?;
    Ok(serde_json::from_str(&text).expect("the report is JSON"))
}

#[test]
fn the_report_counts_frames_gaps_repeats_and_flags() -> Result<()> {
    let mut test = NodeTest::new(contract())
        .id("sink")
        .param("verify", true)
        .input("a", DType::U8, fixed(&[16]));
    for (id, flags) in [(0, 0), (1, 0), (3, flags::INCOMPLETE), (3, 0), (6, 0)] {
        test = test.feed("a", meta(id, flags), &[16], &synth(id));
    }
    let mut corrupt = synth(7);
    corrupt[12] ^= 1;
    let got = report(test.feed("a", meta(7, 0), &[16], &corrupt).end("a"))?;
    assert_eq!(got["node"], "sink");
    assert_eq!(got["epoch"], 0);
    let a = &got["inputs"]["a"];
    assert_eq!(a["frames"], 6);
    assert_eq!(a["first_frame"], 0);
    assert_eq!(a["last_frame"], 7);
    // 2 is missing between 1 and 3, 4 and 5 between 3 and 6.
    assert_eq!(a["gaps"], 3);
    assert_eq!(a["repeats"], 1);
    assert_eq!(a["flagged_incomplete"], 1);
    assert_eq!(a["corrupt"], 1);
    Ok(())
}

#[test]
fn several_inputs_are_reported_apart_and_unverified_payloads_pass() -> Result<()> {
    let got = report(
        NodeTest::new(contract())
            .input("left", DType::U8, fixed(&[16]))
            .input("right", DType::U8, fixed(&[16]))
            .feed("left", meta(0, 0), &[16], &[0; 16])
            .feed("left", meta(1, 0), &[16], &[0; 16])
            .feed("right", meta(0, 0), &[16], &[0; 16])
            .feed("right", meta(1, 0), &[16], &[0; 16])
            .end("left")
            .end("right"),
    )?;
    for side in ["left", "right"] {
        let r = &got["inputs"][side];
        assert_eq!(r["frames"], 2, "{side}");
        assert_eq!(r["corrupt"], 0, "{side}");
    }
    Ok(())
}

#[test]
fn no_report_is_written_unless_asked_and_nothing_is_published() -> Result<()> {
    let ran = NodeTest::new(contract())
        .input("in", DType::U8, fixed(&[1]))
        .feed("in", meta(0, 0), &[1], &[0])
        .end("in")
        .run(run)?;
    assert_eq!(ran.stats().frames_in, 1);
    assert_eq!(ran.stats().frames_out, 0);
    Ok(())
}
