//! The node's body in this process: the simulated camera and image-sequence replay, their
//! outputs captured through `gradeflow_core::testing`.

use gradeflow_camera::{contract, run};
use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed};
use std::path::Path;

const W: u64 = 48;
const H: u64 = 24;

/// The simulated camera at W × H, as fast as taken, for `frames` frames.
fn sim(frames: u64) -> NodeTest {
    NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .param("width", W as i64)
        .param("height", H as i64)
        .param("building", 3)
        .frame_limit(frames)
}

fn f32s(ran: &Run, output: &str) -> Vec<Vec<f32>> {
    ran.frames(output)
        .unwrap()
        .iter()
        .map(|f| f.as_slice::<f32>().unwrap().to_vec())
        .collect()
}

fn bytes(ran: &Run, output: &str) -> Vec<Vec<u8>> {
    ran.frames(output)
        .unwrap()
        .iter()
        .map(|f| f.bytes().to_vec())
        .collect()
}

#[test]
fn every_output_carries_the_frame_id_and_the_intrinsics_are_the_field_of_views() -> Result<()> {
    let ran = sim(3).param("hfov_deg", 90.0).run(run)?;
    let shapes: [(&str, &[u64]); 5] = [
        ("rgb", &[H, W, 3]),
        ("clear", &[H, W, 3]),
        ("depth", &[H, W]),
        ("intrinsics", &[4]),
        ("smoke", &[3]),
    ];
    for (output, shape) in shapes {
        let frames = ran.frames(output)?;
        assert_eq!(frames.len(), 3, "{output}");
        for (id, f) in (0u64..).zip(frames) {
            assert_eq!(f.meta().frame_id, id, "{output}");
            assert_eq!(f.shape(), shape, "{output}");
        }
        assert!(ran.ended(output)?, "{output}");
    }
    // A 90° field of view over 48 pixels: fx = 24 / tan(45°) = 24, principal point centred.
    for k in f32s(&ran, "intrinsics") {
        let want = [24.0, 24.0, 24.0, 12.0];
        assert!(
            k.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-4),
            "{k:?}"
        );
    }
    // The flags of one frame agree on every output.
    for output in ["clear", "depth", "intrinsics", "smoke"] {
        for (a, b) in ran.frames("rgb")?.iter().zip(ran.frames(output)?) {
            assert_eq!(a.meta().flags, b.meta().flags, "{output}");
        }
    }
    Ok(())
}

#[test]
fn depth_beyond_max_depth_is_invalid_and_nearer_depth_unchanged() -> Result<()> {
    let far = sim(1).param("max_depth", 11.18).run(run)?;
    let near = sim(1).param("max_depth", 2.5).run(run)?;
    let (far, near) = (&f32s(&far, "depth")[0], &f32s(&near, "depth")[0]);
    let mut cut = 0;
    for (f, n) in far.iter().zip(near) {
        if f.is_finite() && *f <= 2.5 {
            assert_eq!(f.to_bits(), n.to_bits(), "a depth within both limits");
        } else {
            assert!(
                n.is_nan(),
                "{n} m survives a 2.5 m limit (11.18 m limit: {f})"
            );
            cut += usize::from(f.is_finite());
        }
    }
    assert!(cut > 0, "the building has surfaces beyond 2.5 m in view");
    assert!(far.iter().all(|d| d.is_nan() || (*d > 0.0 && *d <= 11.18)));
    Ok(())
}

#[test]
fn smoke_degrades_only_rgb_and_the_ir_reading_follows_it() -> Result<()> {
    // Scene time runs 20 s per frame id, so 12 frames span both clear and smoky stretches.
    let smoky = sim(12).param("scene_fps", 0.05).run(run)?;
    let clear_air = sim(12)
        .param("scene_fps", 0.05)
        .param("max_beta", 0.0)
        .run(run)?;
    let readings = f32s(&smoky, "smoke");
    let (mut degraded, mut clear) = (0, 0);
    for (i, [ir, beta, transmission]) in readings.iter().map(|r| [r[0], r[1], r[2]]).enumerate() {
        let flagged = smoky.frames("rgb")?[i].meta().flags & flags::DEGRADED != 0;
        assert_eq!(
            flagged,
            beta > 0.0,
            "frame {i}: DEGRADED iff there is smoke"
        );
        assert!(
            (0.0..=gradeflow_camera::MAX_BETA).contains(&beta),
            "β = {beta} beyond max_beta"
        );
        assert!(
            transmission > 0.0 && transmission <= 1.0,
            "frame {i}: T = {transmission}"
        );
        // The IR reading is local, lagging and noisy (smoke::ir_reading): it reads about 400
        // in clean air and climbs with the smoke.
        if beta == 0.0 {
            assert!(ir < 1200.0, "frame {i}: IR {ir} in clear air");
        }
        if beta > 0.0 {
            degraded += 1;
            assert!(transmission < 1.0);
        } else {
            clear += 1;
            assert_eq!(transmission, 1.0);
        }
    }
    assert!(degraded > 0 && clear > 0, "{degraded} smoky, {clear} clear");
    // Smoke never touches depth or the smoke-free image; without it rgb is the clear view.
    assert_eq!(bytes(&smoky, "clear"), bytes(&clear_air, "clear"));
    assert_eq!(bytes(&clear_air, "rgb"), bytes(&clear_air, "clear"));
    let bits = |r: &Run| -> Vec<Vec<u32>> {
        f32s(r, "depth")
            .iter()
            .map(|d| d.iter().map(|x| x.to_bits()).collect())
            .collect()
    };
    assert_eq!(bits(&smoky), bits(&clear_air));
    for (i, r) in readings.iter().enumerate() {
        let (rgb, clear) = (&bytes(&smoky, "rgb")[i], &bytes(&smoky, "clear")[i]);
        assert_eq!(rgb == clear, r[1] == 0.0, "frame {i}");
    }
    assert!(
        clear_air
            .frames("rgb")?
            .iter()
            .all(|f| f.meta().flags & flags::DEGRADED == 0)
    );
    Ok(())
}

#[test]
fn a_frame_id_is_scene_time_times_scene_fps() -> Result<()> {
    // Frame 4 at 20 frames a scene second and frame 2 at 10 are the same instant, 0.2 s.
    let fast = sim(5).param("scene_fps", 20.0).run(run)?;
    let slow = sim(3).param("scene_fps", 10.0).run(run)?;
    for output in ["rgb", "clear"] {
        assert_eq!(bytes(&fast, output)[4], bytes(&slow, output)[2], "{output}");
        assert_ne!(bytes(&fast, output)[4], bytes(&fast, output)[0], "{output}");
    }
    assert_eq!(
        f32s(&fast, "depth")[4]
            .iter()
            .map(|d| d.to_bits())
            .collect::<Vec<_>>(),
        f32s(&slow, "depth")[2]
            .iter()
            .map(|d| d.to_bits())
            .collect::<Vec<_>>()
    );
    Ok(())
}

#[test]
fn only_the_declared_outputs_are_published() -> Result<()> {
    let ran = sim(2)
        .without_output("clear")
        .without_output("depth")
        .without_output("smoke")
        .run(run)?;
    assert_eq!(ran.frames("rgb")?.len(), 2);
    assert_eq!(ran.frames("intrinsics")?.len(), 2);
    assert!(ran.frames("depth").is_err(), "depth is not in the graph");
    Ok(())
}

/// An image sequence of `colours.len()` solid 8 × 4 images captured at `times`.
fn write_sequence(dir: &Path, times: &[f64], colours: &[[u8; 3]]) {
    std::fs::create_dir_all(dir).unwrap();
    for (i, c) in colours.iter().enumerate() {
        image::RgbImage::from_pixel(8, 4, image::Rgb(*c))
            .save(dir.join(format!("{i:03}.png")))
            .unwrap();
    }
    write_ts(&dir.join("ts"), times);
}

fn write_ts(path: &Path, times: &[f64]) {
    let bytes: Vec<u8> = times.iter().flat_map(|t| t.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

const COLOURS: [[u8; 3]; 4] = [[200, 10, 10], [10, 200, 10], [10, 10, 200], [90, 90, 90]];

/// Replay of `images` (captured at 100.00, .10, .20, .30 s) against `radar` timestamps,
/// publishing `rgb` only, `width` × `height`.
fn replay(dir: &Path, radar: &[f64], width: u32, height: u32) -> NodeTest {
    write_sequence(&dir.join("images"), &[100.0, 100.1, 100.2, 100.3], &COLOURS);
    write_ts(&dir.join("radar_ts"), radar);
    NodeTest::new(contract())
        .graph_dir(dir)
        .param("mode", "replay")
        .param("path", "images")
        .param("radar_ts", "radar_ts")
        .param("speed", 0.0)
        .param("width", width as i64)
        .param("height", height as i64)
        .output("rgb", DType::U8, fixed(&[height as u64, width as u64, 3]))
        .without_output("clear")
        .without_output("depth")
        .without_output("intrinsics")
        .without_output("smoke")
}

#[test]
fn replay_takes_the_nearest_image_within_the_tolerance_and_keeps_radar_frame_ids() -> Result<()> {
    let dir = tempfile::tempdir()?;
    // Radar frames 30 ms after images 0 and 1, 60 ms after image 1 (nearer image 2 at
    // 40 ms), 20 ms before image 3, then 80 ms after it (none within 50 ms).
    let radar = [100.03, 100.13, 100.16, 100.28, 100.38];
    let ran = replay(dir.path(), &radar, 8, 4).run(run)?;
    let out = ran.frames("rgb")?;
    let ids: Vec<u64> = out.iter().map(|f| f.meta().frame_id).collect();
    assert_eq!(ids, [0, 1, 2, 3], "radar frame 4 has no image within 50 ms");
    for (f, image) in out.iter().zip([0, 1, 2, 3]) {
        assert_eq!(f.shape(), [4, 8, 3]);
        let want: Vec<u8> = COLOURS[image].repeat(32);
        assert_eq!(f.bytes(), want, "frame {}", f.meta().frame_id);
    }
    assert!(ran.ended("rgb")?);
    // A wider tolerance matches radar frame 4 to image 3, 80 ms away.
    let dir = tempfile::tempdir()?;
    let wide = replay(dir.path(), &radar, 8, 4)
        .param("tolerance_ms", 90.0)
        .run(run)?;
    assert_eq!(wide.frames("rgb")?.len(), 5);
    assert_eq!(wide.frames("rgb")?[4].bytes(), COLOURS[3].repeat(32));
    Ok(())
}

#[test]
fn replayed_images_are_resized_to_the_declared_size_and_a_loop_keeps_counting() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let ran = replay(dir.path(), &[100.0, 100.1], 16, 6)
        .param("loop", true)
        .frame_limit(5)
        .run(run)?;
    let out = ran.frames("rgb")?;
    let ids: Vec<u64> = out.iter().map(|f| f.meta().frame_id).collect();
    assert_eq!(ids, [0, 1, 2, 3, 4]);
    for (i, f) in out.iter().enumerate() {
        assert_eq!(f.shape(), [6, 16, 3]);
        // A solid image stays solid when resized.
        assert_eq!(f.bytes(), COLOURS[i % 2].repeat(96), "frame {i}");
    }
    Ok(())
}

#[test]
fn replay_refuses_outputs_it_cannot_give_and_missing_or_bad_files_naming_the_param() {
    let param_of = |r: Result<Run>| match r {
        Err(Error::Param { name, message }) => (name, message),
        Err(e) => panic!("not a param error: {e}"),
        Ok(_) => panic!("accepted"),
    };
    let dir = tempfile::tempdir().unwrap();
    let (name, message) = param_of(
        replay(dir.path(), &[100.0], 8, 4)
            .output("depth", DType::F32, fixed(&[4, 8]))
            .run(run),
    );
    assert_eq!(name, "mode");
    assert!(message.contains("remove output \"depth\""), "{message}");

    let (name, _) = param_of(
        NodeTest::new(contract())
            .param("mode", "replay")
            .without_output("clear")
            .without_output("depth")
            .without_output("intrinsics")
            .without_output("smoke")
            .run(run),
    );
    assert_eq!(name, "path");

    let dir = tempfile::tempdir().unwrap();
    let test = replay(dir.path(), &[], 8, 4);
    let (name, message) = param_of(test.run(run));
    assert_eq!(name, "radar_ts");
    assert!(message.contains("no radar timestamps"), "{message}");

    let dir = tempfile::tempdir().unwrap();
    let test = replay(dir.path(), &[100.0], 8, 4);
    write_ts(&dir.path().join("images/ts"), &[100.0]);
    let (name, message) = param_of(test.run(run));
    assert_eq!(name, "path");
    assert!(message.contains("1 timestamps for 4 images"), "{message}");
}

#[test]
fn bad_params_are_refused_before_the_body_runs() {
    for (key, value) in [("hfov_deg", 180.0), ("scene_fps", 0.0), ("max_beta", -0.1)] {
        let refused = sim(1).param(key, value).run(run);
        let Err(e) = refused else {
            panic!("{key} = {value} accepted");
        };
        assert!(e.to_string().contains(&format!("params.{key}")), "{e}");
    }
    let Err(e) = sim(1).param("mode", "film").run(run) else {
        panic!("mode film accepted");
    };
    assert!(e.to_string().contains("sim, replay"), "{e}");
}
