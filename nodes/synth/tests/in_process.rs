//! The node's body in this process, its output captured through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_synth::{contract, run};

/// The bytes `gradeflow-sink` with `verify = true` expects of frame `id`, written out by
/// hand: the frame id little-endian, then `id % 251` in every remaining byte.
fn expected_pattern(id: u64, len: usize) -> Vec<u8> {
    let mut want = vec![(id % 251) as u8; len];
    if len >= 8 {
        for (i, b) in want.iter_mut().take(8).enumerate() {
            *b = (id >> (8 * i)) as u8;
        }
    }
    want
}

#[test]
fn each_frame_carries_the_integrity_pattern_of_its_id_in_the_params_dtype_and_shape() -> Result<()>
{
    let ran = NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .param("dtype", "u16")
        .param("shape", vec![2, 3])
        .output("tensor", DType::U16, fixed(&[2, 3]))
        .frame_limit(4)
        .run(run)?;
    let out = ran.frames("tensor")?;
    assert_eq!(out.len(), 4);
    for (id, frame) in (0u64..).zip(out) {
        assert_eq!(frame.meta().frame_id, id);
        assert_eq!(frame.header().dtype(), Some(DType::U16));
        assert_eq!(frame.shape(), [2, 3]);
        // 6 u16 elements: 12 bytes, the first 8 of them the frame id.
        assert_eq!(frame.bytes(), expected_pattern(id, 12));
        assert!(frame.meta().acq_time_ns > 0, "a source stamps acquisition");
    }
    assert!(ran.ended("tensor")?);
    Ok(())
}

#[test]
fn a_payload_shorter_than_a_frame_id_is_all_pattern_and_ids_past_251_wrap() -> Result<()> {
    let ran = NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .param("dtype", "u8")
        .param("shape", vec![3])
        .output("tensor", DType::U8, fixed(&[3]))
        .frame_limit(253)
        .run(run)?;
    let out = ran.frames("tensor")?;
    assert_eq!(out.len(), 253);
    assert_eq!(out[5].bytes(), [5, 5, 5]);
    assert_eq!(out[251].bytes(), [0, 0, 0]);
    assert_eq!(out[252].bytes(), [1, 1, 1]);
    Ok(())
}

#[test]
fn the_frames_param_ends_the_stream_before_the_frame_limit() -> Result<()> {
    let ran = NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .param("shape", vec![4])
        .param("frames", 3)
        .output("tensor", DType::F32, fixed(&[4]))
        .frame_limit(10)
        .run(run)?;
    let ids: Vec<u64> = ran
        .frames("tensor")?
        .iter()
        .map(|f| f.meta().frame_id)
        .collect();
    assert_eq!(ids, [0, 1, 2]);
    assert!(ran.ended("tensor")?);
    assert_eq!(ran.stats().frames_out, 3);
    Ok(())
}

#[test]
fn from_file_publishes_the_file_in_every_frame_and_refuses_a_wrong_size() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let values = [1.5f32, -2.0, 3.25, 1e-3];
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.path().join("t.bin"), &bytes)?;
    let test = |shape: u64| {
        NodeTest::new(contract())
            .graph_dir(dir.path())
            .param("rate_hz", 0.0)
            .param("shape", vec![shape as i64])
            .param("from_file", "t.bin")
            .output("tensor", DType::F32, fixed(&[shape]))
            .frame_limit(2)
    };
    let ran = test(4).run(run)?;
    let out = ran.frames("tensor")?;
    assert_eq!(out.len(), 2);
    for frame in out {
        assert_eq!(frame.as_slice::<f32>()?, values);
    }
    let Err(Error::Param { name, message }) = test(5).run(run) else {
        panic!("a 16-byte file was accepted for 5 f32");
    };
    assert_eq!(name, "from_file");
    assert!(
        message.contains("holds 16 bytes") && message.contains("needs 20"),
        "{message}"
    );
    Ok(())
}

#[test]
fn a_declared_output_that_disagrees_with_the_params_is_refused_naming_it() {
    let shape = NodeTest::new(contract())
        .param("shape", vec![4, 4])
        .output("tensor", DType::F32, fixed(&[4, 5]))
        .frame_limit(1)
        .run(run);
    let Err(e) = shape else {
        panic!("output [4, 5] accepted for shape [4, 4]");
    };
    assert_eq!(e.kind(), ErrorKind::Contract, "{e}");
    assert!(e.to_string().contains("outputs.tensor"), "{e}");
    let dtype = NodeTest::new(contract())
        .param("dtype", "u8")
        .param("shape", vec![4])
        .output("tensor", DType::F32, fixed(&[4]))
        .frame_limit(1)
        .run(run);
    let Err(e) = dtype else {
        panic!("an f32 output accepted for dtype u8");
    };
    assert!(e.to_string().contains("outputs.tensor"), "{e}");
}

#[test]
fn the_shape_is_required_and_a_negative_rate_refused() {
    let missing = NodeTest::new(contract())
        .output("tensor", DType::F32, fixed(&[4]))
        .run(run);
    assert!(
        matches!(&missing, Err(e) if e.to_string().contains("shape")),
        "{:?}",
        missing.err().map(|e| e.to_string())
    );
    let negative = NodeTest::new(contract())
        .param("rate_hz", -1.0)
        .param("shape", vec![4])
        .output("tensor", DType::F32, fixed(&[4]))
        .run(run);
    assert!(matches!(negative, Err(Error::Contract(m)) if m.contains("params.rate_hz")));
}
