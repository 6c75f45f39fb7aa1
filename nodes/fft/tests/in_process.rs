//! The node's body in this process, fed frames through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_fft::{Complex32, RX, TX, contract, run};
use std::f32::consts::TAU;

const CHIRPS: usize = 16;
const SAMPLES: usize = 64;

/// A frame whose every chirp and channel holds the same tone at range bin `bin`: a still
/// target straight ahead.
fn tone(bin: usize) -> Vec<Complex32> {
    let chirp: Vec<Complex32> = (0..SAMPLES)
        .map(|n| Complex32::from_polar(1.0, TAU * (bin * n) as f32 / SAMPLES as f32))
        .collect();
    (0..CHIRPS * TX * RX).flat_map(|_| chirp.clone()).collect()
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 5_000 + frame_id,
        flags: 0,
    }
}

const FRAME: [u64; 4] = [CHIRPS as u64, TX as u64, RX as u64, SAMPLES as u64];

/// `(doppler, range)` of the largest magnitude, summed over both angles.
fn peak(shape: &[u64], spectrum: &[f32]) -> (usize, usize) {
    let &[d, e, a, r, 2] = shape else {
        panic!("spectrum shape {shape:?}");
    };
    let (d, angles, r) = (d as usize, (e * a) as usize, r as usize);
    let mut energy = vec![0f32; d * r];
    for (i, cell) in spectrum.chunks_exact(2).enumerate() {
        let (doppler, range) = (i / (angles * r), i % r);
        energy[doppler * r + range] += cell[0];
    }
    let best = (0..energy.len())
        .max_by(|&x, &y| energy[x].total_cmp(&energy[y]))
        .expect("a spectrum");
    (best / r, best % r)
}

#[test]
fn a_tone_lands_in_its_range_bin_at_zero_doppler() -> Result<()> {
    let ran = NodeTest::new(contract())
        .feed_slice("raw", meta(3), &FRAME, &tone(10))
        .feed_slice("raw", meta(4), &FRAME, &tone(27))
        .end("raw")
        .run(run)?;
    let out = ran.frames("spectrum")?;
    assert_eq!(out.len(), 2);
    // Doppler is fftshifted: zero velocity sits in the middle.
    for (frame, bin) in out.iter().zip([10, 27]) {
        assert_eq!(frame.shape(), [16, 2, 8, 64, 2]);
        assert_eq!(
            peak(frame.shape(), frame.as_slice::<f32>()?),
            (CHIRPS / 2, bin)
        );
    }
    assert_eq!(out[0].meta(), meta(3));
    assert!(ran.ended("spectrum")?);
    Ok(())
}

#[test]
fn padding_refines_the_range_bins() -> Result<()> {
    let ran = NodeTest::new(contract())
        .param("range_size", 128)
        .param("magnitude", "sqrt")
        .feed_slice("raw", meta(0), &FRAME, &tone(10))
        .end("raw")
        .run(run)?;
    let frame = &ran.frames("spectrum")?[0];
    assert_eq!(frame.shape(), [16, 2, 8, 128, 2]);
    assert_eq!(
        peak(frame.shape(), frame.as_slice::<f32>()?),
        (CHIRPS / 2, 20)
    );
    Ok(())
}

#[test]
fn a_declared_output_that_the_params_cannot_give_is_refused_at_start() {
    let declared = NodeTest::new(contract())
        .input("raw", DType::C32, fixed(&FRAME))
        .output("spectrum", DType::F32, fixed(&[16, 2, 8, 64, 2]))
        .param("range_size", 128)
        .end("raw")
        .run(run);
    let Err(Error::Port(message)) = declared else {
        panic!("expected the output shape to be refused");
    };
    assert!(
        message.contains("fix the graph's output shape"),
        "{message}"
    );
    let too_small = NodeTest::new(contract())
        .param("range_size", 32)
        .feed_slice("raw", meta(0), &FRAME, &tone(1))
        .end("raw")
        .run(run);
    assert!(matches!(too_small, Err(Error::Param { name, .. }) if name == "range_size"));
    let unknown = NodeTest::new(contract())
        .param("magnitude", "log")
        .end("raw")
        .run(run);
    // The contract's choices refuse it before the body runs, naming the param.
    let Err(refused) = unknown else {
        panic!("magnitude \"log\" was accepted");
    };
    let refused = refused.to_string();
    assert!(
        refused.contains("magnitude") && refused.contains("linear, sqrt"),
        "{refused}"
    );
}
