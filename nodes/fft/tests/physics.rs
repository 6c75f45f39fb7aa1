//! Physical sanity of the spectrum, independent of xwr: point targets land in the bins the
//! radar geometry predicts, and bad input is an error, not a panic.

use gradeflow_fft::{
    Axis, AxisOptions, Complex32, Config, FftError, Processor, RX, Representation, TX, iq_from_iiqq,
};
use std::f64::consts::TAU;

const CHIRPS: usize = 64;
const SAMPLES: usize = 256;

/// A point target in FFT-bin units: `range` cycles over the chirp's samples (the beat
/// frequency), `doppler` cycles over the frame's chirps (the phase advance per chirp),
/// `az` and `el` cycles per virtual element (sin θ / 2 at half-wavelength spacing).
struct Target {
    amplitude: f64,
    range: f64,
    doppler: f64,
    az: f64,
    el: f64,
}

/// Virtual-array (row, column) of each TX–RX pair of the AWR1843Boost.
fn position(tx: usize, rx: usize) -> (usize, usize) {
    match tx {
        0 => (1, rx),
        1 => (0, 2 + rx),
        _ => (1, 4 + rx),
    }
}

fn frame(targets: &[Target]) -> Vec<Complex32> {
    let mut z = vec![Complex32::ZERO; CHIRPS * TX * RX * SAMPLES];
    for (i, v) in z.iter_mut().enumerate() {
        let (d, tx, rx, n) = (
            i / (TX * RX * SAMPLES),
            i / (RX * SAMPLES) % TX,
            i / SAMPLES % RX,
            i % SAMPLES,
        );
        let (row, col) = position(tx, rx);
        for t in targets {
            let cycles = t.range * n as f64 / SAMPLES as f64
                + t.doppler * d as f64 / CHIRPS as f64
                + t.az * col as f64
                + t.el * row as f64;
            let (s, c) = (TAU * cycles).sin_cos();
            *v += Complex32::new((t.amplitude * c) as f32, (t.amplitude * s) as f32);
        }
    }
    z
}

fn spectrum(p: &mut Processor, z: &[Complex32]) -> Vec<Complex32> {
    let mut out = vec![Complex32::ZERO; p.output_len()];
    p.spectrum(z, &mut out).unwrap();
    out
}

fn peak(p: &Processor, spectrum: &[Complex32]) -> ([usize; 4], f32) {
    let [_, e, a, r] = p.output_shape();
    let (i, z) = spectrum
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.norm_sqr().total_cmp(&y.1.norm_sqr()))
        .unwrap();
    (
        [i / (e * a * r), i / (a * r) % e, i / r % a, i % r],
        z.norm(),
    )
}

#[test]
fn point_target_lands_in_the_predicted_bins() {
    // Range bin 40 (1.75 m at GRT-indoor's 4.37 cm bins), Doppler bin +5, azimuth 2 cycles
    // per 8 elements (half-wavelength spacing: sin θ = 0.5, 30°), at the array's height
    // (both rows in phase).
    let z = frame(&[Target {
        amplitude: 1000.0,
        range: 40.0,
        doppler: 5.0,
        az: 2.0 / 8.0,
        el: 0.0,
    }]);
    let mut p = Processor::new(CHIRPS, SAMPLES, &Config::default()).unwrap();
    let spectrum = spectrum(&mut p, &z);
    let (at, magnitude) = peak(&p, &spectrum);
    // Doppler 5 → 32 + 5 after fftshift; elevation: the sum of the rows is bin 1 (the
    // difference, bin 0); azimuth bin 2 → 4 + 2; range is not shifted.
    assert_eq!(at, [37, 1, 6, 40]);
    // All 12 virtual elements add coherently over 64 chirps × 256 samples.
    let coherent = 1000.0 * 12.0 * (CHIRPS * SAMPLES) as f32;
    assert!(
        (magnitude / coherent - 1.0).abs() < 1e-4,
        "{magnitude} vs {coherent}"
    );
    // On the range and Doppler grid the target leaks into no other range or Doppler bin;
    // at its own (Doppler, range) the sparse array (row 0 has 4 of 8 elements) leaves angle
    // side lobes, all well below the peak.
    let [_, e, a, r] = p.output_shape();
    for (i, z) in spectrum.iter().enumerate() {
        let (d, rg) = (i / (e * a * r), i % r);
        let m = z.norm();
        if (d, rg) != (37, 40) {
            assert!(m < 1e-4 * magnitude, "bin {i}: {m}");
        } else if m < magnitude {
            assert!(m < 0.7 * magnitude, "bin {i}: {m}");
        }
    }
}

#[test]
fn targets_split_by_elevation_and_keep_their_bins_when_windowed_and_padded() {
    let z = frame(&[
        Target {
            amplitude: 1000.0,
            range: 100.0,
            doppler: -7.0,
            az: -1.0 / 8.0,
            el: 0.0,
        },
        // Half a cycle between the rows: only the difference bin (elevation 0) sees it.
        Target {
            amplitude: 500.0,
            range: 20.0,
            doppler: 3.0,
            az: 0.0,
            el: 0.5,
        },
    ]);
    let windowed = AxisOptions {
        window: true,
        size: None,
    };
    let config = Config {
        range: windowed,
        doppler: windowed,
        elevation: windowed,
        azimuth: AxisOptions {
            window: true,
            size: Some(16),
        },
    };
    let mut p = Processor::new(CHIRPS, SAMPLES, &config).unwrap();
    let spectrum = spectrum(&mut p, &z);
    let [_, e, a, r] = p.output_shape();
    let at = |d: usize, el: usize, az: usize, rg: usize| spectrum[((d * e + el) * a + az) * r + rg];
    assert_eq!(peak(&p, &spectrum).0, [32 - 7, 1, 8 - 2, 100]);
    // The second target: Doppler 32 + 3, elevation difference bin, azimuth 0 → 8 of 16.
    // Row 0 has only 4 elements to row 1's 8, so the rows never cancel completely: with the
    // azimuth window, weights 6.1 vs 8 give a difference/sum ratio of 14.1 / 1.9.
    let second = at(35, 0, 8, 20).norm();
    let sum_bin = at(35, 1, 8, 20).norm();
    assert!(second > 5.0 * sum_bin, "{second} vs {sum_bin}");
    let around = [at(34, 0, 8, 20), at(35, 0, 7, 20), at(35, 0, 8, 21)];
    assert!(around.iter().all(|z| z.norm() < second), "{around:?}");
}

#[test]
fn int16_frames_go_through_the_dca1000_layout() {
    // A constant sample 3 + 4j everywhere: IIQQ words Q Q I I = 4 4 3 3.
    let raw: Vec<i16> = [4, 4, 3, 3].repeat(CHIRPS * TX * RX * SAMPLES / 2);
    let iq = iq_from_iiqq(&raw).unwrap();
    let mut p = Processor::new(CHIRPS, SAMPLES, &Config::default()).unwrap();
    let spectrum = spectrum(&mut p, &iq);
    let (at, magnitude) = peak(&p, &spectrum);
    // DC in range, Doppler and angle: Doppler 32, elevation sum 1, azimuth 4, range 0.
    assert_eq!(at, [32, 1, 4, 0]);
    assert!((magnitude - 5.0 * 12.0 * (CHIRPS * SAMPLES) as f32).abs() < 1.0);
    let dc = spectrum[((32 * 2 + 1) * 8 + 4) * SAMPLES];
    assert!((dc.arg() - 4f32.atan2(3.0)).abs() < 1e-5, "{dc}");
}

#[test]
fn bad_input_is_an_error() {
    let config = Config::default();
    assert_eq!(
        Processor::new(0, 256, &config).unwrap_err(),
        FftError::EmptyAxis(Axis::Doppler)
    );
    assert_eq!(
        Processor::new(64, 0, &config).unwrap_err(),
        FftError::EmptyAxis(Axis::Range)
    );
    let pad = |size| AxisOptions {
        window: false,
        size: Some(size),
    };
    let cases = [
        (
            Config {
                range: pad(128),
                ..config
            },
            Axis::Range,
            256,
        ),
        (
            Config {
                doppler: pad(0),
                ..config
            },
            Axis::Doppler,
            64,
        ),
        (
            Config {
                elevation: pad(1),
                ..config
            },
            Axis::Elevation,
            2,
        ),
        (
            Config {
                azimuth: pad(4),
                ..config
            },
            Axis::Azimuth,
            8,
        ),
    ];
    for (c, axis, len) in cases {
        let err = Processor::new(64, 256, &c).unwrap_err();
        assert!(matches!(err, FftError::Padding { axis: a, len: l, .. } if a == axis && l == len));
        assert!(err.to_string().contains(&axis.to_string()), "{err}");
    }
    let huge = Config {
        range: pad(1 << 40),
        ..config
    };
    assert!(matches!(
        Processor::new(64, 256, &huge),
        Err(FftError::TooLarge { .. })
    ));
    let overflow = Config {
        range: pad(usize::MAX),
        doppler: pad(usize::MAX),
        ..config
    };
    assert!(matches!(
        Processor::new(64, 256, &overflow),
        Err(FftError::TooLarge { .. })
    ));

    let mut p = Processor::new(64, 256, &config).unwrap();
    let (n_in, n_out) = (64 * 12 * 256, 64 * 2 * 8 * 256);
    assert_eq!((p.input_len(), p.output_len()), (n_in, n_out));
    let mut out = vec![Complex32::ZERO; n_out];
    let mut repr_out = vec![0f32; 2 * n_out];
    let repr = Representation::default();
    for len in [0, n_in - 1, n_in + 1, 2 * n_in] {
        let input = vec![Complex32::ZERO; len];
        let err = p.spectrum(&input, &mut out).unwrap_err();
        assert_eq!(err, length(n_in, len), "{err}");
        let err = p.represent(&input, &repr, &mut repr_out).unwrap_err();
        assert_eq!(err, length(n_in, len), "{err}");
    }
    let input = vec![Complex32::ZERO; n_in];
    for len in [0, n_out - 1, n_out + 1] {
        let err = p
            .spectrum(&input, &mut vec![Complex32::ZERO; len])
            .unwrap_err();
        assert!(
            matches!(err, FftError::Length { expected, got, .. } if expected == n_out && got == len)
        );
    }
    for len in [0, n_out, 2 * n_out - 1, 2 * n_out + 1] {
        let err = p
            .represent(&input, &repr, &mut vec![0f32; len])
            .unwrap_err();
        assert!(
            matches!(err, FftError::Length { expected, got, .. } if expected == 2 * n_out && got == len)
        );
    }
    // The processor is still usable after rejecting input.
    assert!(p.spectrum(&input, &mut out).is_ok());
    assert!(p.represent(&input, &repr, &mut repr_out).is_ok());
    assert_eq!(iq_from_iiqq(&[0; 10]), Err(FftError::IiqqLength(10)));
}

fn length(expected: usize, got: usize) -> FftError {
    FftError::Length {
        what: "input frame [chirps, 3, 4, samples]",
        expected,
        got,
    }
}

#[test]
fn tiny_and_odd_shapes_work() {
    for (chirps, samples) in [(1, 1), (3, 5), (7, 13), (2, 9)] {
        let mut p = Processor::new(chirps, samples, &Config::default()).unwrap();
        let z = vec![Complex32::new(1.0, 0.0); chirps * TX * RX * samples];
        let spectrum = spectrum(&mut p, &z);
        let dc = spectrum.iter().map(|z| z.norm()).fold(0.0, f32::max);
        assert!(
            (dc - (12 * chirps * samples) as f32).abs() < 1e-3,
            "{chirps}x{samples}: {dc}"
        );
    }
}
