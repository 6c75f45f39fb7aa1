//! The node's body in this process: a tiny split written with the crate's writer is
//! replayed, its frames captured through `gradeflow_core::testing`.

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, fixed};
use gradeflow_dataset::format::{Array, CameraMeta, FORMAT, Meta, RadarKind, RadarMeta, SmokeMeta};
use gradeflow_dataset::writer::{Frame, Radar, SplitWriter};
use gradeflow_dataset::{contract, run};
use gradeflow_fft::Complex32;
use std::path::Path;

const FRAMES: u64 = 4;
/// Raw radar frames of `[2, 3, 4, 4]` int16 words: `[2, 3, 4, 2]` complex samples.
const RADAR: [u64; 4] = [2, 3, 4, 4];
const W: usize = 3;
const H: usize = 2;

/// Frame i's arrays, distinct per frame and array.
struct Values {
    radar: Vec<i16>,
    rgb: Vec<u8>,
    clear: Vec<u8>,
    depth: Vec<f32>,
    smoke: [f32; 3],
    intrinsics: [f32; 4],
}

fn values(i: u64) -> Values {
    let i16s = RADAR.iter().product::<u64>();
    let mut depth: Vec<f32> = (0..W * H)
        .map(|j| 1.0 + i as f32 + j as f32 * 0.25)
        .collect();
    depth[4] = f32::NAN;
    Values {
        radar: (0..i16s).map(|j| (i * 100 + j) as i16 - 150).collect(),
        rgb: (0..W * H * 3)
            .map(|j| (i as usize * 18 + j) as u8)
            .collect(),
        clear: (0..W * H * 3)
            .map(|j| 250 - (i as usize * 18 + j) as u8)
            .collect(),
        depth,
        smoke: [400.0 + i as f32, 0.01 * i as f32, 1.0 - 0.1 * i as f32],
        intrinsics: [2.0, 2.0, 1.5, 1.0],
    }
}

fn write_split(dir: &Path) {
    let meta = Meta {
        format: FORMAT.into(),
        frames: FRAMES,
        buildings: vec![7],
        frame_stride: 5,
        scene_fps: 10.0,
        radar: RadarMeta::new(RadarKind::Raw, "tiny", 0.1, 11.18, 0.05),
        camera: CameraMeta::new(W, H, [2.0, 2.0, 1.5, 1.0]),
        smoke: SmokeMeta::new(0.32),
    };
    let mut w = SplitWriter::create(dir, meta, &RADAR).unwrap();
    for i in 0..FRAMES {
        let v = values(i);
        w.push(&Frame {
            radar: Radar::Raw(&v.radar),
            rgb: &v.rgb,
            clear: &v.clear,
            depth: &v.depth,
            smoke: v.smoke,
            intrinsics: v.intrinsics,
            building: 7,
            frame: i * 5,
        })
        .unwrap();
    }
    w.finish().unwrap();
}

/// The node over the split in `dir`, declaring `raw`, `rgb`, `depth` and `smoke`.
fn node(dir: &Path) -> NodeTest {
    NodeTest::new(contract())
        .graph_dir(dir)
        .param("path", ".")
        .output("raw", DType::C32, fixed(&[2, 3, 4, 2]))
        .output("rgb", DType::U8, fixed(&[H as u64, W as u64, 3]))
        .output("depth", DType::F32, fixed(&[H as u64, W as u64]))
        .output("smoke", DType::F32, fixed(&[3]))
}

/// The complex samples of IIQQ words, decoded by hand: each group `Q0 Q1 I0 I1`.
fn iq(words: &[i16]) -> Vec<Complex32> {
    words
        .chunks_exact(4)
        .flat_map(|w| {
            let [q0, q1, i0, i1] = [w[0], w[1], w[2], w[3]].map(f32::from);
            [Complex32::new(i0, q0), Complex32::new(i1, q1)]
        })
        .collect()
}

/// Check that frame `k` of every output holds the split's frame `index`, with frame id `id`.
fn assert_frame(ran: &Run, k: usize, index: u64, id: u64) {
    let v = values(index);
    let frame = |name: &str| &ran.frames(name).unwrap()[k];
    for name in ["raw", "rgb", "depth", "smoke"] {
        assert_eq!(frame(name).meta().frame_id, id, "{name}");
    }
    assert_eq!(frame("raw").as_slice::<Complex32>().unwrap(), iq(&v.radar));
    assert_eq!(frame("rgb").bytes(), v.rgb);
    let depth = frame("depth").as_slice::<f32>().unwrap();
    assert!(
        depth
            .iter()
            .zip(&v.depth)
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    assert_eq!(frame("smoke").as_slice::<f32>().unwrap(), v.smoke);
}

#[test]
fn every_declared_output_replays_its_array_frame_by_frame() -> Result<()> {
    let dir = tempfile::tempdir()?;
    write_split(dir.path());
    let ran = node(dir.path()).run(run)?;
    for name in ["raw", "rgb", "depth", "smoke"] {
        assert_eq!(ran.frames(name)?.len(), FRAMES as usize, "{name}");
        assert!(ran.ended(name)?, "{name}");
    }
    for i in 0..FRAMES {
        assert_frame(&ran, i as usize, i, i);
    }
    assert!(
        ran.frames("clear").is_err(),
        "clear is not declared, so not read"
    );
    Ok(())
}

#[test]
fn start_and_frames_pick_a_window_and_a_loop_goes_on_counting() -> Result<()> {
    let dir = tempfile::tempdir()?;
    write_split(dir.path());
    let window = node(dir.path())
        .param("start", 1)
        .param("frames", 2)
        .run(run)?;
    assert_eq!(window.frames("rgb")?.len(), 2);
    // Frame ids count the frames replayed: index 1 is frame 0.
    assert_frame(&window, 0, 1, 0);
    assert_frame(&window, 1, 2, 1);
    let looped = node(dir.path())
        .param("start", 2)
        .param("loop", true)
        .frame_limit(5)
        .run(run)?;
    assert_eq!(looped.frames("rgb")?.len(), 5);
    for (k, index) in [2, 3, 2, 3, 2].into_iter().enumerate() {
        assert_frame(&looped, k, index, k as u64);
    }
    Ok(())
}

#[test]
fn a_rate_paces_the_replay() -> Result<()> {
    let dir = tempfile::tempdir()?;
    write_split(dir.path());
    let ran = node(dir.path()).param("rate_hz", 50.0).run(run)?;
    let acq: Vec<u64> = ran
        .frames("rgb")?
        .iter()
        .map(|f| f.meta().acq_time_ns)
        .collect();
    // Four frames 20 ms apart.
    assert!(acq[3] - acq[0] >= 58_000_000, "{acq:?}");
    Ok(())
}

#[test]
fn outputs_that_disagree_with_the_split_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    write_split(dir.path());
    let wrong_shape = node(dir.path())
        .output("rgb", DType::U8, fixed(&[H as u64, W as u64 + 1, 3]))
        .run(run);
    let Err(e) = wrong_shape else {
        panic!("rgb of the wrong width accepted");
    };
    assert!(e.to_string().contains("outputs.rgb"), "{e}");

    // An rgb.npy that holds floats.
    std::fs::copy(
        dir.path().join(Array::Depth.file()),
        dir.path().join(Array::Rgb.file()),
    )
    .unwrap();
    let Err(Error::Contract(message)) = node(dir.path()).run(run) else {
        panic!("a float rgb.npy accepted");
    };
    assert!(
        message.contains("output `rgb` needs rgb.npy of |u1, it holds <f4"),
        "{message}"
    );

    let none = NodeTest::new(contract())
        .graph_dir(dir.path())
        .param("path", ".")
        .run(run);
    assert!(
        matches!(&none, Err(Error::Contract(m)) if m.contains("declares none")),
        "{:?}",
        none.err().map(|e| e.to_string())
    );
}

#[test]
fn a_start_past_the_end_or_a_missing_array_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_split(dir.path());
    let past = node(dir.path()).param("start", FRAMES as i64).run(run);
    let Err(Error::Param { name, message }) = past else {
        panic!("start {FRAMES} accepted");
    };
    assert_eq!(name, "start");
    assert!(message.contains("past the split's 4 frames"), "{message}");

    std::fs::remove_file(dir.path().join(Array::Smoke.file())).unwrap();
    let Err(e) = node(dir.path()).run(run) else {
        panic!("a split without smoke.npy accepted");
    };
    assert_eq!(e.kind(), ErrorKind::Configuration, "{e}");
    assert!(
        e.report().to_string().contains("smoke.npy"),
        "{}",
        e.report()
    );
}
