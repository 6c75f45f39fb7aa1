//! The node's body in this process: the simulator and recorded sessions as sources, and the
//! live capture's configuration refusals, through `gradeflow_core::testing`. (Live capture
//! itself, over UDP from the fake DCA1000, is in `tests/node.rs` and `tests/dca1000.rs`.)

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run};
use gradeflow_radar::variation::UnitVariation;
use gradeflow_radar::{FmcwConfig, contract, run};
use num_complex::Complex32;
use std::f64::consts::TAU;
use std::path::Path;

const LOOPS: usize = 64;
const CHANNELS: usize = 12;
const SAMPLES: usize = 256;
const FRAME: usize = LOOPS * CHANNELS * SAMPLES;
/// int16 words of a recorded frame: I and Q of every sample.
const WORDS: usize = 2 * FRAME;

fn sim() -> NodeTest {
    NodeTest::new(contract())
        .param("rate_hz", 0.0)
        .param("building", 2)
}

fn frames(ran: &Run) -> Vec<Vec<Complex32>> {
    ran.frames("raw")
        .unwrap()
        .iter()
        .map(|f| f.as_slice::<Complex32>().unwrap().to_vec())
        .collect()
}

#[test]
fn simulated_frames_are_int16_valued_raw_frames_numbered_to_the_frame_limit() -> Result<()> {
    let ran = sim().frame_limit(2).run(run)?;
    let out = ran.frames("raw")?;
    assert_eq!(out.len(), 2);
    for (id, f) in (0u64..).zip(out) {
        assert_eq!(f.meta().frame_id, id);
        assert_eq!(f.shape(), [64, 3, 4, 256]);
        assert_eq!(f.meta().flags, 0, "a simulated frame is complete and clean");
        assert!(f.meta().acq_time_ns > 0);
        let x = f.as_slice::<Complex32>()?;
        let int16 = |v: f32| v.fract() == 0.0 && (-32768.0..=32767.0).contains(&v);
        assert!(x.iter().all(|z| int16(z.re) && int16(z.im)));
        assert!(x.iter().any(|z| z.norm() > 100.0), "the building returns");
    }
    assert!(ran.ended("raw")?);
    Ok(())
}

#[test]
fn noise_is_thermal_with_the_params_sigma_and_the_scene_is_deterministic() -> Result<()> {
    let clean = frames(&sim().param("noise", 0.0).frame_limit(1).run(run)?);
    let noisy = frames(&sim().param("noise", 8.0).frame_limit(1).run(run)?);
    let again = frames(&sim().param("noise", 8.0).frame_limit(1).run(run)?);
    assert_eq!(
        noisy, again,
        "the same (building, frame) gives the same frame"
    );
    // The difference is the noise, rounded: per I and per Q, zero mean and σ² + 1/6 (two
    // independent roundings) within 2 %, σ being the param scaled by the noise floor that
    // building 2's radar drew.
    let sigma = 8.0 * 10f64.powf(UnitVariation::draw(2).noise_db / 20.0);
    let d: Vec<f64> = noisy[0]
        .iter()
        .zip(&clean[0])
        .flat_map(|(n, c)| [(n.re - c.re) as f64, (n.im - c.im) as f64])
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64;
    assert!(mean.abs() < 0.05, "mean {mean}");
    assert!(
        (var.sqrt() / (sigma * sigma + 1.0 / 6.0).sqrt() - 1.0).abs() < 0.02,
        "σ = {}, expected {sigma}",
        var.sqrt()
    );
    let other = frames(
        &sim()
            .param("building", 5)
            .param("noise", 0.0)
            .frame_limit(1)
            .run(run)?,
    );
    assert_ne!(other[0], clean[0], "another building, another scene");
    Ok(())
}

#[test]
fn a_frame_id_is_scene_time_times_scene_fps() -> Result<()> {
    let fast = frames(
        &sim()
            .param("noise", 0.0)
            .param("scene_fps", 20.0)
            .frame_limit(3)
            .run(run)?,
    );
    let slow = frames(
        &sim()
            .param("noise", 0.0)
            .param("scene_fps", 10.0)
            .frame_limit(2)
            .run(run)?,
    );
    // Frame 2 at 20 frames a scene second and frame 1 at 10 are the same instant, 0.1 s.
    assert_eq!(fast[2], slow[1]);
    assert_ne!(fast[2], fast[0]);
    Ok(())
}

/// Power per range bin of one frame: |DFT over fast time|², summed over the first 8 chirps
/// and all 12 channels.
fn range_profile(frame: &[Complex32]) -> Vec<f64> {
    let mut power = vec![0.0; SAMPLES];
    for chirp in frame.chunks_exact(SAMPLES).take(8 * CHANNELS) {
        for (k, p) in power.iter_mut().enumerate() {
            let (mut re, mut im) = (0.0, 0.0);
            for (n, z) in chirp.iter().enumerate() {
                let (s, c) = (-TAU * (k * n) as f64 / SAMPLES as f64).sin_cos();
                re += z.re as f64 * c - z.im as f64 * s;
                im += z.re as f64 * s + z.im as f64 * c;
            }
            *p += re * re + im * im;
        }
    }
    power
}

#[test]
fn the_scene_is_at_one_range_under_either_chirp_profile() -> Result<()> {
    // FMCW: a target at R beats at f = 2·R·S/c, in bin f·N/fs; so R = bin·c·fs/(2·S·N).
    let ranges = |name: &str| -> Result<(Vec<f64>, Vec<f64>)> {
        let cfg = FmcwConfig::profile(name).unwrap();
        let ran = sim()
            .param("noise", 0.0)
            .param("profile", name)
            .frame_limit(1)
            .run(run)?;
        let bin = 299_792_458.0 * cfg.sample_rate / (2.0 * cfg.slope_hz_per_s * SAMPLES as f64);
        let range = (0..SAMPLES).map(|k| k as f64 * bin).collect();
        Ok((range, range_profile(&frames(&ran)[0])))
    };
    let centroid = |(r, p): &(Vec<f64>, Vec<f64>), max: f64| {
        let keep = |i: &usize| r[*i] < max;
        let total: f64 = (0..SAMPLES).filter(keep).map(|i| p[i]).sum();
        (0..SAMPLES).filter(keep).map(|i| r[i] * p[i]).sum::<f64>() / total
    };
    let (indoor, outdoor) = (ranges("grt_indoor")?, ranges("rover_outdoor")?);
    // Both see the same surfaces within the indoor profile's 11 m, in bins twice as wide
    // outdoors, so the power-weighted mean range agrees (the strongest bin need not: a
    // surface spread over two indoor bins is one outdoor bin).
    let (c_in, c_out) = (centroid(&indoor, 11.0), centroid(&outdoor, 11.0));
    assert!((1.0..11.0).contains(&c_in), "mean range {c_in:.2} m");
    assert!(
        (c_in - c_out).abs() < 0.15,
        "mean range {c_in:.3} m indoors, {c_out:.3} m outdoors"
    );
    Ok(())
}

/// A red-rover radar directory of `n` frames whose words are distinct per frame and
/// position, with `valid` flags.
fn write_rover(dir: &Path, n: usize, valid: &[u8], shape: [usize; 4]) -> Vec<Vec<i16>> {
    std::fs::create_dir_all(dir).unwrap();
    let frames: Vec<Vec<i16>> = (0..n)
        .map(|f| {
            (0..WORDS)
                .map(|i| ((i * 7 + f * 1000) % 60_001) as i32 - 30_000)
                .map(|v| v as i16)
                .collect()
        })
        .collect();
    let iq: Vec<u8> = frames
        .iter()
        .flatten()
        .flat_map(|w| w.to_le_bytes())
        .collect();
    std::fs::write(dir.join("iq"), iq).unwrap();
    let ts: Vec<u8> = (0..n)
        .flat_map(|i| (1.7e9 + i as f64 * 0.05).to_le_bytes())
        .collect();
    std::fs::write(dir.join("ts"), ts).unwrap();
    std::fs::write(dir.join("valid"), valid).unwrap();
    let meta = format!(
        r#"{{"iq": {{"format": "raw", "type": "i2", "shape": {shape:?}}}, "ts": {{"format": "raw", "type": "f8", "shape": []}}}}"#
    );
    std::fs::write(dir.join("meta.json"), meta).unwrap();
    frames
}

/// The complex samples of `words` decoded by hand: each group of four words is
/// `Q0 Q1 I0 I1` (q_first) or `I0 I1 Q0 Q1` (i_first).
fn decode(words: &[i16], q_first: bool) -> Vec<Complex32> {
    words
        .chunks_exact(4)
        .flat_map(|w| {
            let [a, b, c, d] = [w[0], w[1], w[2], w[3]].map(f32::from);
            if q_first {
                [Complex32::new(c, a), Complex32::new(d, b)]
            } else {
                [Complex32::new(a, c), Complex32::new(b, d)]
            }
        })
        .collect()
}

fn replay(dir: &Path) -> NodeTest {
    NodeTest::new(contract())
        .graph_dir(dir)
        .param("mode", "replay")
        .param("path", "radar")
        .param("speed", 0.0)
}

#[test]
fn a_recorded_session_replays_its_words_as_iq_and_flags_invalid_frames() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let words = write_rover(&dir.path().join("radar"), 3, &[1, 0, 1], [64, 3, 4, 512]);
    let ran = replay(dir.path()).run(run)?;
    let out = ran.frames("raw")?;
    assert_eq!(out.len(), 3);
    for (i, f) in out.iter().enumerate() {
        assert_eq!(f.meta().frame_id, i as u64);
        let incomplete = f.meta().flags & flags::INCOMPLETE != 0;
        assert_eq!(incomplete, i == 1, "frame {i}: the capture zero-filled it");
        assert!(f.as_slice::<Complex32>()? == decode(&words[i], true).as_slice());
    }
    assert!(ran.ended("raw")?);
    let i_first = replay(dir.path())
        .param("lane_order", "i_first")
        .frame_limit(1)
        .run(run)?;
    assert!(i_first.frames("raw")?[0].as_slice::<Complex32>()? == decode(&words[0], false));
    Ok(())
}

#[test]
fn a_looping_replay_keeps_counting_frame_ids_up_to_the_frame_limit() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let words = write_rover(&dir.path().join("radar"), 2, &[1, 1], [64, 3, 4, 512]);
    let ran = replay(dir.path())
        .param("loop", true)
        .frame_limit(5)
        .run(run)?;
    let out = ran.frames("raw")?;
    assert_eq!(out.len(), 5);
    for (i, f) in out.iter().enumerate() {
        assert_eq!(f.meta().frame_id, i as u64);
        assert!(f.as_slice::<Complex32>()? == decode(&words[i % 2], true));
    }
    Ok(())
}

#[test]
fn a_bin_capture_replays_at_its_rate() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let words = write_rover(&dir.path().join("radar"), 3, &[1, 1, 1], [64, 3, 4, 512]);
    std::fs::copy(dir.path().join("radar/iq"), dir.path().join("capture.bin"))?;
    let start = now_ns();
    let ran = replay(dir.path())
        .param("path", "capture.bin")
        .param("speed", 1.0)
        .param("rate_hz", 50.0)
        .run(run)?;
    let out = ran.frames("raw")?;
    assert_eq!(out.len(), 3);
    assert!(out[2].as_slice::<Complex32>()? == decode(&words[2], true));
    // No timestamps in a .bin: frames 20 ms apart at 50 Hz, so the third is not due
    // before 40 ms have passed.
    let acq: Vec<u64> = out.iter().map(|f| f.meta().acq_time_ns).collect();
    assert!(acq.windows(2).all(|w| w[0] < w[1]), "{acq:?}");
    assert!(acq[2] - start >= 40_000_000, "{acq:?} from {start}");
    Ok(())
}

fn param_error(r: Result<Run>) -> (String, String) {
    match r {
        Err(Error::Param { name, message }) => (name, message),
        Err(e) => panic!("not a param error: {e}"),
        Ok(_) => panic!("accepted"),
    }
}

#[test]
fn recordings_of_another_shape_or_size_are_refused_naming_the_profile() {
    let dir = tempfile::tempdir().unwrap();
    write_rover(&dir.path().join("radar"), 1, &[1], [32, 3, 4, 1024]);
    let (name, message) = param_error(replay(dir.path()).run(run));
    assert_eq!(name, "path");
    assert!(
        message.contains("recorded frames are [32, 3, 4, 1024]")
            && message.contains("chirp profile grt_indoor"),
        "{message}"
    );
    std::fs::write(dir.path().join("half.bin"), vec![0u8; WORDS]).unwrap();
    let (name, message) = param_error(
        replay(dir.path())
            .param("path", "half.bin")
            .param("profile", "rover_outdoor")
            .run(run),
    );
    assert_eq!(name, "path");
    assert!(
        message.contains(&format!("{WORDS} bytes"))
            && message.contains("rover_outdoor (33.500 MHz/µs"),
        "{message}"
    );
    let (name, _) = param_error(NodeTest::new(contract()).param("mode", "replay").run(run));
    assert_eq!(name, "path");
}

#[test]
fn live_capture_settings_are_refused_before_anything_is_sent() {
    let capture = || {
        NodeTest::new(contract())
            .param("mode", "dca1000")
            .param("configure", false)
            .param("receive_thread", false)
    };
    let (name, message) = param_error(capture().param("bind", "radar.local").run(run));
    assert_eq!(name, "bind");
    assert!(message.contains("radar.local"), "{message}");
    // A free loopback port, for the data socket to bind.
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let (name, message) = param_error(
        capture()
            .param("bind", "127.0.0.1")
            .param("data_port", i64::from(port))
            .param("radar_cli", "/dev/null")
            .run(run),
    );
    assert_eq!(name, "radar_cfg");
    assert!(message.contains("/dev/null"), "{message}");
    let Err(e) = NodeTest::new(contract())
        .param("profile", "marine")
        .run(run)
    else {
        panic!("profile marine accepted");
    };
    assert!(e.to_string().contains("grt_indoor, rover_outdoor"), "{e}");
}
