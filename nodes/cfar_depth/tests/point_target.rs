//! The baseline end to end on simulated frames: a point target is detected where it is.

use gradeflow_cfar_depth::{CfarDepth, CfarParams};
use gradeflow_fft::Complex32;
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::sim::{SimParams, Synthesizer, point_target};

fn detect(range: f64, az_deg: f64, el_deg: f64, speed: f64) -> Vec<gradeflow_cfar_depth::Point> {
    let cfg = FmcwConfig::grt_indoor();
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    let t = point_target(
        &SimParams::default(),
        range,
        az.sin() * el.cos(),
        el.sin(),
        1.0,
        speed,
        0.0,
    );
    let mut frame = vec![Complex32::new(0.0, 0.0); 64 * 3 * 4 * 256];
    Synthesizer::new(cfg.clone()).synthesize(&[t], 2.0, 9, &mut frame);
    CfarDepth::new(cfg, CfarParams::default())
        .unwrap()
        .detect(&frame)
        .unwrap()
}

#[test]
fn a_point_target_is_detected_at_its_position() {
    for (range, az, el, speed) in [
        (3.0, 0.0, 0.0, 0.0),
        (5.0, 25.0, 0.0, 0.4),
        (6.0, -30.0, 10.0, -0.6),
    ] {
        let pts = detect(range, az, el, speed);
        let best = pts
            .iter()
            .max_by(|a, b| a.power.total_cmp(&b.power))
            .expect("a detection");
        let r = (best.x * best.x + best.y * best.y + best.z * best.z).sqrt() as f64;
        let got_az = (best.x as f64 / r).asin().to_degrees();
        let got_el = (best.z as f64 / r).asin().to_degrees();
        assert!((r - range).abs() < 0.1, "range {r} vs {range}");
        assert!((got_az - az).abs() < 4.0, "azimuth {got_az} vs {az}");
        assert!((got_el - el).abs() < 8.0, "elevation {got_el} vs {el}");
        assert!(
            (best.speed as f64 - speed).abs() < 0.08,
            "speed {} vs {speed}",
            best.speed
        );
        assert!(
            pts.len() < 40,
            "noise should not pass CFAR: {} detections",
            pts.len()
        );
    }
}

/// The simulator follows xwr's image order: through the xwr-exact processor, a target on
/// the right lands in a higher azimuth bin, and one receding in a higher Doppler bin.
#[test]
fn simulated_targets_follow_xwr_image_order() {
    use gradeflow_fft::{Config, Processor};
    let cfg = FmcwConfig::grt_indoor();
    let peak = |az_deg: f64, speed: f64| {
        let t = point_target(
            &SimParams::default(),
            4.0,
            az_deg.to_radians().sin(),
            0.0,
            1.0,
            speed,
            0.0,
        );
        let mut frame = vec![Complex32::new(0.0, 0.0); 64 * 3 * 4 * 256];
        Synthesizer::new(cfg.clone()).synthesize(&[t], 0.0, 1, &mut frame);
        let mut p = Processor::new(64, 256, &Config::default()).unwrap();
        let mut spec = vec![Complex32::new(0.0, 0.0); p.output_len()];
        p.spectrum(&frame, &mut spec).unwrap();
        let (i, _) = spec
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.norm_sqr().total_cmp(&b.1.norm_sqr()))
            .unwrap();
        let (d, az) = (i / (2 * 8 * 256), (i / 256) % 8);
        (d, az)
    };
    let (_, centre) = peak(0.0, 0.0);
    assert_eq!(centre, 4, "boresight is the middle bin after fftshift");
    assert!(peak(35.0, 0.0).1 > 4, "right → higher azimuth bin");
    assert!(peak(-35.0, 0.0).1 < 4, "left → lower azimuth bin");
    assert!(peak(0.0, 0.5).0 > 32, "receding → higher Doppler bin");
    assert!(peak(0.0, -0.5).0 < 32, "approaching → lower Doppler bin");
}
