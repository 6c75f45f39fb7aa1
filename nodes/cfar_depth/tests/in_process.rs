//! The node's body in this process: simulated radar frames of point targets fed in, depth
//! images captured, through `gradeflow_core::testing`.

use gradeflow_cfar_depth::{contract, run};
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, fixed};
use gradeflow_fft::Complex32;
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::sim::{SimParams, Synthesizer, point_target};

const FRAME: [u64; 4] = [64, 3, 4, 256];
const W: usize = 64;
const H: usize = 32;

/// A raw frame of one still point target at `range` metres, `az_deg` right of boresight,
/// `el_deg` up, with 2 ADC counts of noise.
fn target(range: f64, az_deg: f64, el_deg: f64) -> Vec<Complex32> {
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    let t = point_target(
        &SimParams::default(),
        range,
        az.sin() * el.cos(),
        el.sin(),
        1.0,
        0.0,
        0.0,
    );
    let mut frame = vec![Complex32::new(0.0, 0.0); 64 * 3 * 4 * 256];
    Synthesizer::new(FmcwConfig::grt_indoor()).synthesize(&[t], 2.0, 9, &mut frame);
    frame
}

fn meta(frame_id: u64) -> FrameMeta {
    FrameMeta {
        frame_id,
        acq_time_ns: 9_000 + frame_id,
        flags: flags::DEGRADED,
    }
}

/// The node with a W × H grid of 90° field of view, no splat and no hole filling.
fn node() -> NodeTest {
    NodeTest::new(contract())
        .param("width", W as i64)
        .param("height", H as i64)
        .param("hfov_deg", 90.0)
        .param("splat", 0)
        .param("fill", false)
}

/// The pinhole pixel (u, v) of a point at `range`, `az_deg`, `el_deg`, and its z-depth:
/// fx = fy = W/2 / tan(45°) = W/2, principal point centred.
fn pixel(range: f64, az_deg: f64, el_deg: f64) -> (usize, usize, f32) {
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    let (x, y, z) = (
        range * el.cos() * az.sin(),
        range * el.cos() * az.cos(),
        range * el.sin(),
    );
    let f = W as f64 / 2.0;
    let u = (W as f64 / 2.0 + f * x / y).floor() as usize;
    let v = (H as f64 / 2.0 - f * z / y).floor() as usize;
    (u, v, y as f32)
}

/// The depth nearest in the image to pixel (u, v) within `radius` pixels, if any.
fn depth_near(depth: &[f32], (u, v): (usize, usize), radius: usize) -> Option<f32> {
    let mut best: Option<(usize, f32)> = None;
    for y in v.saturating_sub(radius)..=(v + radius).min(H - 1) {
        for x in u.saturating_sub(radius)..=(u + radius).min(W - 1) {
            let d = depth[y * W + x];
            let dist = x.abs_diff(u) + y.abs_diff(v);
            if d.is_finite() && best.is_none_or(|(b, _)| dist < b) {
                best = Some((dist, d));
            }
        }
    }
    best.map(|(_, d)| d)
}

#[test]
fn a_point_target_is_drawn_at_its_pixel_with_its_z_depth() -> Result<()> {
    let targets = [(3.0, 0.0, 0.0), (5.0, 25.0, 0.0), (6.0, -30.0, 10.0)];
    let mut test = node();
    for (i, &(r, az, el)) in targets.iter().enumerate() {
        test = test.feed_slice("raw", meta(i as u64 + 4), &FRAME, &target(r, az, el));
    }
    let ran = test.end("raw").run(run)?;
    let out = ran.frames("depth")?;
    assert_eq!(out.len(), 3);
    for (f, (i, &(r, az, el))) in out.iter().zip(targets.iter().enumerate()) {
        assert_eq!(f.meta(), meta(i as u64 + 4), "frame id and flags carried");
        assert_eq!(f.shape(), [H as u64, W as u64]);
        let depth = f.as_slice::<f32>()?;
        let (u, v, z) = pixel(r, az, el);
        // Azimuth within a few degrees and elevation within ~8° (two rows of a 2 × 8 array)
        // put the point within a few pixels of its own.
        let got = depth_near(depth, (u, v), 4)
            .unwrap_or_else(|| panic!("nothing near pixel ({u}, {v}) for {r} m at {az}°"));
        assert!(
            (got - z).abs() < 0.2,
            "z-depth {got} vs {z} ({r} m at {az}°)"
        );
        let drawn = depth.iter().filter(|d| d.is_finite()).count();
        assert!(drawn < 40, "noise should not pass CFAR: {drawn} pixels");
    }
    assert!(ran.ended("depth")?);
    Ok(())
}

#[test]
fn splat_and_fill_spread_a_point_over_its_square_and_its_row() -> Result<()> {
    let frame = target(4.0, 0.0, 0.0);
    let (u, v, z) = pixel(4.0, 0.0, 0.0);
    let one = |t: NodeTest| -> Result<Vec<f32>> {
        let ran = t
            .feed_slice("raw", meta(0), &FRAME, &frame)
            .end("raw")
            .run(run)?;
        Ok(ran.frames("depth")?[0].as_slice::<f32>()?.to_vec())
    };
    let plain = one(node())?;
    let splat = one(node().param("splat", 2))?;
    // Every pixel a point covers in the plain image covers its 5 × 5 square when splatted.
    for (i, d) in plain.iter().enumerate() {
        if d.is_finite() {
            let (x, y) = (i % W, i / W);
            for yy in y.saturating_sub(2)..=(y + 2).min(H - 1) {
                for xx in x.saturating_sub(2)..=(x + 2).min(W - 1) {
                    let s = splat[yy * W + xx];
                    assert!(s.is_finite() && s <= *d, "({xx}, {yy}): {s} vs {d}");
                }
            }
        }
    }
    assert!(splat.iter().filter(|d| d.is_finite()).count() >= 25);
    let filled = one(node().param("fill", true))?;
    let rows_with_points: Vec<usize> = (0..H)
        .filter(|y| plain[y * W..][..W].iter().any(|d| d.is_finite()))
        .collect();
    assert!(!rows_with_points.is_empty());
    for y in 0..H {
        let row = &filled[y * W..][..W];
        if rows_with_points.contains(&y) {
            assert!(row.iter().all(|d| d.is_finite()), "row {y} filled");
        } else {
            assert!(row.iter().all(|d| d.is_nan()), "row {y} has no return");
        }
    }
    assert!((depth_near(&filled, (u, v), 4).unwrap() - z).abs() < 0.2);
    Ok(())
}

/// `detections`, when declared, is the splatted image before hole filling, and `depth` is
/// the same as without it.
#[test]
fn detections_are_the_depth_image_before_its_holes_are_filled() -> Result<()> {
    let frame = target(4.0, 10.0, 0.0);
    let one = |t: NodeTest, output: &str| -> Result<Vec<u32>> {
        let ran = t
            .feed_slice("raw", meta(0), &FRAME, &frame)
            .end("raw")
            .run(run)?;
        // Bits, so that NaN (no return) compares equal to NaN.
        Ok(ran.frames(output)?[0]
            .as_slice::<f32>()?
            .iter()
            .map(|d| d.to_bits())
            .collect())
    };
    let filled = || node().param("splat", 1).param("fill", true);
    let unfilled = node().param("splat", 1).without_output("detections");
    let detections = one(filled(), "detections")?;
    assert_eq!(detections, one(unfilled, "depth")?);
    assert!(detections.iter().any(|b| f32::from_bits(*b).is_finite()));
    assert_eq!(
        one(filled(), "depth")?,
        one(filled().without_output("detections"), "depth")?
    );
    Ok(())
}

#[test]
fn both_cfar_kinds_find_the_target_and_a_high_threshold_finds_nothing() -> Result<()> {
    let frame = target(5.0, 10.0, 0.0);
    let (u, v, z) = pixel(5.0, 10.0, 0.0);
    let depth = |t: NodeTest| -> Result<Vec<f32>> {
        let ran = t
            .feed_slice("raw", meta(0), &FRAME, &frame)
            .end("raw")
            .run(run)?;
        Ok(ran.frames("depth")?[0].as_slice::<f32>()?.to_vec())
    };
    for kind in ["ca", "caso"] {
        let d = depth(node().param("cfar", kind))?;
        let got = depth_near(&d, (u, v), 4).expect("the target");
        assert!((got - z).abs() < 0.2, "{kind}: {got} vs {z}");
    }
    let none = depth(node().param("threshold", vec![1e12, 1e12]))?;
    assert!(
        none.iter().all(|d| d.is_nan()),
        "nothing is 1e12 over the noise"
    );
    Ok(())
}

#[test]
fn inputs_and_params_the_contract_refuses_are_refused_naming_them() {
    let other_frames = node()
        .input("raw", DType::C32, fixed(&[32, 3, 4, 256]))
        .end("raw")
        .run(run);
    let Err(e) = other_frames else {
        panic!("frames of 32 chirps accepted");
    };
    assert_eq!(e.kind(), ErrorKind::Contract, "{e}");
    assert!(e.to_string().contains("inputs.raw"), "{e}");
    let bad_kind = node().param("cfar", "os").end("raw").run(run);
    assert!(
        matches!(&bad_kind, Err(e) if e.to_string().contains("caso, ca")),
        "{:?}",
        bad_kind.err().map(|e| e.to_string())
    );
    let zero = node()
        .param("threshold", vec![0.0, 3.0])
        .end("raw")
        .run(run);
    assert!(
        matches!(&zero, Err(e) if e.to_string().contains("params.threshold")),
        "{:?}",
        zero.err().map(|e| e.to_string())
    );
    // A declared output of another size than the params give is refused at the first frame.
    let wrong_size = node()
        .output("depth", DType::F32, fixed(&[128, 256]))
        .feed_slice("raw", meta(0), &FRAME, &target(3.0, 0.0, 0.0))
        .end("raw")
        .run(run);
    let Err(e) = wrong_size else {
        panic!("a 64 × 32 image published on a [128, 256] output");
    };
    assert_eq!(e.kind(), ErrorKind::Contract, "{e}");
}
