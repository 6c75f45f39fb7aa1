//! The node's body in this process, fed frames through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_passthrough::{contract, run};
use std::time::Instant;

fn meta(frame_id: u64, flags: u32) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 1_000 + frame_id,
        flags,
    }
}

#[test]
fn frames_and_their_metadata_pass_unchanged_and_the_end_ends_the_run() -> Result<()> {
    let frames: Vec<Vec<f32>> = (0..5)
        .map(|i| (0..6).map(|j| (i * 10 + j) as f32).collect())
        .collect();
    let mut test = NodeTest::new(contract()).input("in", DType::F32, fixed(&[2, 3]));
    for (i, data) in frames.iter().enumerate() {
        test = test.feed_slice("in", meta(i as u64 + 7, flags::DEGRADED), &[2, 3], data);
    }
    let ran = test.end("in").run(run)?;
    let out = ran.frames("out")?;
    assert_eq!(out.len(), frames.len());
    for (i, (got, want)) in out.iter().zip(&frames).enumerate() {
        assert_eq!(got.meta(), meta(i as u64 + 7, flags::DEGRADED));
        assert_eq!(got.shape(), [2, 3]);
        assert_eq!(got.as_slice::<f32>()?, want.as_slice());
    }
    assert!(ran.ended("out")?);
    assert_eq!(ran.stats().frames_in, 5);
    assert_eq!(ran.stats().dropped(), 0);
    Ok(())
}

#[test]
fn nothing_can_follow_the_end() {
    let after_end = NodeTest::new(contract())
        .input("in", DType::U8, fixed(&[1]))
        .end("in")
        .feed("in", meta(0, 0), &[1], &[1])
        .run(run);
    let Err(e) = after_end else {
        panic!("a frame after the end was accepted");
    };
    assert_eq!(e.kind(), ErrorKind::Configuration);
    assert!(e.to_string().contains("after its end-of-stream"), "{e}");
}

#[test]
fn any_dtype_and_a_symbolic_shape_pass_byte_for_byte() -> Result<()> {
    let producer = vec![Dim::Symbol("N".into())];
    let ran = NodeTest::new(contract())
        .input("in", DType::U8, producer)
        .feed("in", meta(0, 0), &[3], &[1, 2, 3])
        .feed("in", meta(1, 0), &[5], &[9, 8, 7, 6, 5])
        .end("in")
        .run(run)?;
    let out = ran.frames("out")?;
    assert_eq!(out[0].bytes(), [1, 2, 3]);
    assert_eq!(out[1].bytes(), [9, 8, 7, 6, 5]);
    Ok(())
}

#[test]
fn the_delay_param_holds_each_frame_and_is_range_checked() -> Result<()> {
    let start = Instant::now();
    let ran = NodeTest::new(contract())
        .param("delay_ms", 20.0)
        .input("in", DType::U8, fixed(&[1]))
        .feed("in", meta(0, 0), &[1], &[1])
        .feed("in", meta(1, 0), &[1], &[2])
        .end("in")
        .run(run)?;
    assert_eq!(ran.frames("out")?.len(), 2);
    assert!(start.elapsed().as_millis() >= 40, "{:?}", start.elapsed());
    let refused = NodeTest::new(contract())
        .param("delay_ms", -1.0)
        .input("in", DType::U8, fixed(&[1]))
        .end("in")
        .run(run);
    assert!(matches!(refused, Err(Error::Contract(m)) if m.contains("params.delay_ms")));
    Ok(())
}
