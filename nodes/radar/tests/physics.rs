//! Physics of the simulator, checked on synthesised frames with a direct DFT (independent
//! of the FFT node): targets peak in the expected range, Doppler and azimuth bins, targets
//! closer than the range resolution merge, and received power falls as R⁻⁴.

use faer::c32;
use gradeflow_radar::FmcwConfig;
use gradeflow_radar::config::element_phase;
use gradeflow_radar::sim::{Scatterer, SimParams, Synthesizer, point_target};
use std::f64::consts::TAU;

const NS: usize = 256;
const LOOPS: usize = 64;

fn frame(targets: &[Scatterer]) -> Vec<c32> {
    let cfg = FmcwConfig::grt_indoor();
    let mut out = vec![c32::new(0.0, 0.0); LOOPS * 3 * 4 * NS];
    Synthesizer::new(cfg).synthesize(targets, 0.0, 1, &mut out);
    out
}

fn sample(f: &[c32], chirp: usize, tx: usize, rx: usize) -> &[c32] {
    &f[((chirp * 3 + tx) * 4 + rx) * NS..][..NS]
}

/// DFT of `x` at fractional bin `k` of an `n`-point transform.
fn dft_at(x: &[c32], k: f64, n: usize) -> (f64, f64) {
    x.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, z)| {
        let ph = -TAU * k * i as f64 / n as f64;
        (
            re + z.re as f64 * ph.cos() - z.im as f64 * ph.sin(),
            im + z.re as f64 * ph.sin() + z.im as f64 * ph.cos(),
        )
    })
}

fn power(x: &[c32], k: f64, n: usize) -> f64 {
    let (re, im) = dft_at(x, k, n);
    re * re + im * im
}

fn range_spectrum(f: &[c32]) -> Vec<f64> {
    (0..NS)
        .map(|k| power(sample(f, 0, 0, 0), k as f64, NS))
        .collect()
}

fn argmax(v: &[f64]) -> usize {
    v.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0
}

fn target(range: f64, velocity: f64, az_deg: f64) -> Scatterer {
    let az = az_deg.to_radians();
    point_target(
        &SimParams::default(),
        range,
        az.sin(),
        0.0,
        1.0,
        velocity,
        0.3,
    )
}

#[test]
fn point_target_peaks_in_the_expected_range_bin() {
    let cfg = FmcwConfig::grt_indoor();
    for r in [1.0, 3.3, 7.77, 10.5] {
        let bin = argmax(&range_spectrum(&frame(&[target(r, 0.0, 0.0)])));
        let expected = r / cfg.range_resolution();
        assert!(
            (bin as f64 - expected).abs() <= 1.0,
            "range {r} m: bin {bin}, expected {expected:.1}"
        );
    }
}

#[test]
fn moving_target_peaks_in_the_expected_doppler_bin() {
    let cfg = FmcwConfig::grt_indoor();
    for v in [-0.9, -0.3, 0.0, 0.5, 1.1] {
        let f = frame(&[target(4.0, v, 0.0)]);
        let k = (4.0 / cfg.range_resolution()).round();
        // Range bin value per chirp, then a Doppler DFT with fftshift (bin 32 = zero speed).
        let slow: Vec<c32> = (0..LOOPS)
            .map(|c| {
                let (re, im) = dft_at(sample(&f, c, 0, 0), k, NS);
                c32::new(re as f32, im as f32)
            })
            .collect();
        let spec: Vec<f64> = (0..LOOPS)
            .map(|b| power(&slow, b as f64 - 32.0, LOOPS))
            .collect();
        let bin = argmax(&spec) as f64;
        let expected = 32.0 + v / cfg.velocity_resolution();
        assert!(
            (bin - expected).abs() <= 1.0,
            "speed {v} m/s: bin {bin}, expected {expected:.1}"
        );
    }
}

#[test]
fn static_target_peaks_in_the_expected_azimuth_bin() {
    let cfg = FmcwConfig::grt_indoor();
    let k = (5.0 / cfg.range_resolution()).round();
    for az in [-40.0f64, -15.0, 0.0, 20.0, 45.0] {
        let f = frame(&[target(5.0, 0.0, az)]);
        // Row 1 of the virtual array: TX1·RX1–4 at columns 0–3, TX3·RX1–4 at columns 4–7.
        let row: Vec<c32> = [
            (0, 0),
            (0, 1),
            (0, 2),
            (0, 3),
            (2, 0),
            (2, 1),
            (2, 2),
            (2, 3),
        ]
        .iter()
        .map(|&(tx, rx)| {
            let (re, im) = dft_at(sample(&f, 0, tx, rx), k, NS);
            c32::new(re as f32, im as f32)
        })
        .collect();
        // Zero-padded 64-point azimuth DFT with fftshift: bin 32 is boresight, right is up.
        let spec: Vec<f64> = (0..64).map(|b| power(&row, b as f64 - 32.0, 64)).collect();
        let bin = argmax(&spec) as f64;
        let expected = 32.0 + 64.0 * az.to_radians().sin() / 2.0;
        assert!(
            (bin - expected).abs() <= 1.0,
            "azimuth {az}°: bin {bin}, expected {expected:.1}"
        );
    }
}

/// Local maxima of the range spectrum within 6 dB of its peak.
fn peaks(spec: &[f64]) -> Vec<usize> {
    let max = spec.iter().cloned().fold(0.0, f64::max);
    (1..spec.len() - 1)
        .filter(|&i| spec[i] > spec[i - 1] && spec[i] >= spec[i + 1] && spec[i] > max / 4.0)
        .collect()
}

#[test]
fn targets_closer_than_the_range_resolution_merge_and_farther_ones_separate() {
    let cfg = FmcwConfig::grt_indoor();
    let dr = cfg.range_resolution();
    let close = frame(&[
        target(4.0, 0.0, 0.0),
        Scatterer {
            phase: 1.0,
            ..target(4.0 + 0.5 * dr, 0.0, 0.0)
        },
    ]);
    assert_eq!(
        peaks(&range_spectrum(&close)).len(),
        1,
        "half a bin apart must merge"
    );
    let apart = frame(&[
        target(4.0, 0.0, 0.0),
        Scatterer {
            phase: 1.0,
            ..target(4.0 + 3.0 * dr, 0.0, 0.0)
        },
    ]);
    assert_eq!(
        peaks(&range_spectrum(&apart)).len(),
        2,
        "three bins apart must separate"
    );
}

#[test]
fn received_power_falls_with_the_fourth_power_of_range() {
    let cfg = FmcwConfig::grt_indoor();
    let peak = |r: f64| {
        power(
            sample(&frame(&[target(r, 0.0, 0.0)]), 0, 0, 0),
            r / cfg.range_resolution(),
            NS,
        )
    };
    for (r1, r2) in [(2.0, 4.0), (1.5, 6.0)] {
        let ratio = peak(r1) / peak(r2);
        let expected = (r2 / r1).powi(4);
        assert!(
            (ratio / expected - 1.0).abs() < 0.05,
            "{r1} m vs {r2} m: ratio {ratio:.1}, expected {expected:.1}"
        );
    }
}

#[test]
fn frames_are_deterministic_and_noise_depends_on_the_seed() {
    let cfg = FmcwConfig::grt_indoor();
    let s = Synthesizer::new(cfg);
    let t = [target(3.0, 0.2, 10.0)];
    let run = |seed| {
        let mut out = vec![c32::new(0.0, 0.0); LOOPS * 3 * 4 * NS];
        s.synthesize(&t, 2.0, seed, &mut out);
        out
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
    assert!(
        run(5)
            .iter()
            .all(|z| z.re.fract() == 0.0 && z.im.fract() == 0.0),
        "values are int16 counts"
    );
}

#[test]
fn iiqq_words_round_trip_through_the_dca1000_layout() {
    let f = frame(&[target(2.0, 0.1, 5.0)]);
    let mut words = vec![0i16; f.len() * 2];
    gradeflow_radar::sim::to_iiqq(&f, &mut words);
    let back = gradeflow_fft::iq_from_iiqq(&words).unwrap();
    assert_eq!(back, f);
}

/// Every sample of a frame against the signal model evaluated directly, per scatterer and
/// sample: `a·exp(j(2π f τ + speckle + Doppler per slot · (loop·tx_count + tx) + element))`.
/// Speeds are put on the synthesiser's Doppler grid (a quarter bin), where it is exact.
#[test]
fn every_sample_matches_the_signal_model_evaluated_directly() {
    let cfg = FmcwConfig::grt_indoor();
    let [loops, ntx, nrx, _] = cfg.frame_shape();
    let lambda = cfg.wavelength();
    // The speed whose phase advances by `quarter_bins` quarter Doppler bins per loop.
    let on_grid = |quarter_bins: f64| {
        quarter_bins * TAU / (4 * loops) as f64 * lambda / (TAU * 2.0 * cfg.slot_s() * ntx as f64)
    };
    let targets: Vec<Scatterer> = [
        (1.3, 0.0, 20.0, 0.1, 900.0),
        (2.7, 3.0, -35.0, -0.2, 1400.0),
        (2.71, 3.0, 10.0, 0.0, 700.0),
        (5.9, -7.0, 0.0, 0.3, 2500.0),
        (8.4, 41.0, 60.0, -0.1, 400.0),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(range, quarter_bins, az_deg, w, amplitude))| {
        let az: f64 = f64::to_radians(az_deg);
        Scatterer {
            range,
            radial_velocity: on_grid(quarter_bins),
            u: az.sin() * (1.0f64 - w * w).sqrt(),
            w,
            amplitude,
            phase: 0.7 * i as f64,
        }
    })
    .collect();
    let got = frame(&targets);
    let mut worst = 0.0f64;
    for c in 0..loops {
        for tx in 0..ntx {
            for rx in 0..nrx {
                for (k, z) in sample(&got, c, tx, rx).iter().enumerate() {
                    let (mut re, mut im) = (0.0f64, 0.0f64);
                    for s in &targets {
                        let t = k as f64 / cfg.sample_rate;
                        let tau = 2.0 * s.range / gradeflow_radar::config::C;
                        let fast =
                            TAU * (cfg.start_hz + cfg.slope_hz_per_s * (cfg.adc_start_s + t)) * tau;
                        let per_slot = TAU * 2.0 * s.radial_velocity * cfg.slot_s() / lambda;
                        let ph = fast
                            + s.phase
                            + per_slot * (c * ntx + tx) as f64
                            + element_phase(tx, rx, s.u, s.w);
                        re += s.amplitude * ph.cos();
                        im += s.amplitude * ph.sin();
                    }
                    let err = (z.re as f64 - re.round())
                        .abs()
                        .max((z.im as f64 - im.round()).abs());
                    worst = worst.max(err);
                }
            }
        }
    }
    // int16 rounding of a float32 sum of five terms: at most one count apart.
    assert!(worst <= 1.0, "largest difference {worst} counts");
}
