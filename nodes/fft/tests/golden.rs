//! The Rust processor against xwr 0.5.1's numpy AWR1843Boost RSP, on the golden vectors in
//! `tests/golden/fft/` (made by `tools/golden/xwr_fft_golden.py`; see its header).
//!
//! The metric. Float32 FFT rounding error is absolute: each output bin is a sum over the
//! whole frame, so its error scales with the frame's energy, not with that bin's value.
//! Bins near the noise floor or in a window's side-lobe nulls carry relative errors far above
//! float32 precision while being correct to 1e-7 of the peak. So the primary bound is
//! `max |rust − xwr| / max |xwr| ≤ 1e-4` over the whole spectrum (the requirement; the
//! measured value is about 1e-7), and the secondary bound is elementwise,
//! `|rust − xwr| / |xwr| ≤ 1e-3` for every bin above 1e-3 of the peak, where rounding cannot
//! excuse a wrong value. An I/Q swap, a missing fftshift, a wrong virtual-array placement or a
//! missing window all move energy between bins and give errors of order 1 on both metrics
//! (the last two tests show that the metric catches them).

use gradeflow_fft::{
    AxisOptions, Complex32, Config, Magnitude, Processor, Representation, iq_from_iiqq,
};
use serde_json::Value;
use std::path::PathBuf;

#[path = "common/golden_case.rs"]
mod golden_case;
use golden_case::config;

const MAX_REL_TO_PEAK: f64 = 1e-4;
const ELEMENTWISE_FLOOR: f64 = 1e-3;
const MAX_ELEMENTWISE: f64 = 1e-3;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/fft")
}

fn meta() -> Value {
    let text = std::fs::read_to_string(dir().join("golden.json")).expect("golden.json");
    serde_json::from_str(&text).expect("golden.json is JSON")
}

fn load<T: npyz::Deserialize>(file: &str) -> (Vec<usize>, Vec<T>) {
    let bytes = std::fs::read(dir().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap_or_else(|e| panic!("{file}: {e}"));
    let shape = npy.shape().iter().map(|&d| d as usize).collect();
    (
        shape,
        npy.into_vec().unwrap_or_else(|e| panic!("{file}: {e}")),
    )
}

#[derive(Debug)]
struct Errors {
    rel_to_peak: f64,
    elementwise: f64,
}

fn spectrum(p: &mut Processor, iq: &[Complex32]) -> Vec<Complex32> {
    let mut out = vec![Complex32::ZERO; p.output_len()];
    p.spectrum(iq, &mut out).unwrap();
    out
}

fn compare(got: &[Complex32], want: &[Complex32]) -> Errors {
    assert_eq!(got.len(), want.len());
    let norm = |z: Complex32| f64::from(z.re).hypot(f64::from(z.im));
    let peak = want.iter().map(|&z| norm(z)).fold(0.0, f64::max);
    assert!(peak > 0.0);
    let mut e = Errors {
        rel_to_peak: 0.0,
        elementwise: 0.0,
    };
    for (&g, &w) in got.iter().zip(want) {
        let diff = norm(g - w);
        let diff = if diff.is_nan() { f64::INFINITY } else { diff };
        e.rel_to_peak = e.rel_to_peak.max(diff / peak);
        if norm(w) >= ELEMENTWISE_FLOOR * peak {
            e.elementwise = e.elementwise.max(diff / norm(w));
        }
    }
    e
}

/// Frames of a case (int16 IIQQ, `[batch, chirps, 3, 4, 2N]`) and xwr's spectra.
struct Case {
    name: String,
    config: Config,
    frame_shape: [usize; 2],
    frames: Vec<Vec<i16>>,
    spectra: Vec<Vec<Complex32>>,
    spectrum_shape: Vec<usize>,
}

fn cases() -> Vec<Case> {
    let meta = meta();
    let cases = meta["cases"].as_array().expect("cases");
    assert!(cases.len() >= 2);
    cases
        .iter()
        .map(|c| {
            let (fshape, raw) = load::<i16>(c["frames"].as_str().unwrap());
            let (sshape, spec) = load::<Complex32>(c["spectrum"].as_str().unwrap());
            assert_eq!(fshape.len(), 5);
            assert_eq!(fshape[0], sshape[0]);
            let frame_len = raw.len() / fshape[0];
            let spec_len = spec.len() / sshape[0];
            Case {
                name: c["name"].as_str().unwrap().into(),
                config: config(c),
                frame_shape: [fshape[1], fshape[4] / 2],
                frames: raw.chunks(frame_len).map(<[i16]>::to_vec).collect(),
                spectra: spec.chunks(spec_len).map(<[Complex32]>::to_vec).collect(),
                spectrum_shape: sshape[1..].to_vec(),
            }
        })
        .collect()
}

#[test]
fn golden_vectors_come_from_xwr_0_5_1() {
    let meta = meta();
    assert_eq!(meta["xwr"], "0.5.1");
    assert_eq!(meta["rsp"], "xwr.rsp.numpy.AWR1843Boost");
    let names: Vec<&str> = meta["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    // GRT's configuration and a windowed, padded one are both covered.
    assert!(
        names.contains(&"grt") && names.contains(&"hann_az16"),
        "{names:?}"
    );
}

#[test]
fn spectrum_matches_xwr_on_every_golden_vector() {
    for case in cases() {
        let [chirps, samples] = case.frame_shape;
        let mut p = Processor::new(chirps, samples, &case.config).unwrap();
        assert_eq!(
            p.output_shape().to_vec(),
            case.spectrum_shape,
            "{}",
            case.name
        );
        for (i, (raw, want)) in case.frames.iter().zip(&case.spectra).enumerate() {
            let iq = iq_from_iiqq(raw).unwrap();
            let e = compare(&spectrum(&mut p, &iq), want);
            eprintln!("{} frame {i}: {e:?}", case.name);
            assert!(
                e.rel_to_peak <= MAX_REL_TO_PEAK,
                "{} frame {i}: {e:?}",
                case.name
            );
            assert!(
                e.elementwise <= MAX_ELEMENTWISE,
                "{} frame {i}: {e:?}",
                case.name
            );
        }
    }
}

/// The node's published tensor against the same representation computed in f64 from xwr's
/// spectrum: magnitude within 1e-4 of the largest, phase within 1e-4 turns wherever the bin
/// is above 1e-3 of the peak (below, the phase of a rounding-sized value is noise).
#[test]
fn representation_matches_xwr_spectrum() {
    for case in cases() {
        let [chirps, samples] = case.frame_shape;
        let mut p = Processor::new(chirps, samples, &case.config).unwrap();
        let iq = iq_from_iiqq(&case.frames[0]).unwrap();
        for magnitude in [Magnitude::Linear, Magnitude::Sqrt] {
            let repr = Representation {
                magnitude,
                scale: 1e-3,
            };
            let mut out = vec![0f32; 2 * p.output_len()];
            p.represent(&iq, &repr, &mut out).unwrap();
            let want: Vec<(f64, f64, f64)> = case.spectra[0]
                .iter()
                .map(|z| {
                    let (re, im) = (f64::from(z.re), f64::from(z.im));
                    let norm = re.hypot(im);
                    let m = match magnitude {
                        Magnitude::Linear => 1e-3 * norm,
                        Magnitude::Sqrt => 1e-3 * norm.sqrt(),
                    };
                    let tau = std::f64::consts::TAU;
                    (m, im.atan2(re).rem_euclid(tau) / tau, norm)
                })
                .collect();
            let peak_m = want.iter().map(|w| w.0).fold(0.0, f64::max);
            let peak = want.iter().map(|w| w.2).fold(0.0, f64::max);
            let (mut mag_err, mut phase_err) = (0f64, 0f64);
            for (got, &(m, phase, norm)) in out.chunks_exact(2).zip(&want) {
                mag_err = mag_err.max((f64::from(got[0]) - m).abs() / peak_m);
                assert!(
                    (0.0..1.0).contains(&got[1]),
                    "{}: phase {}",
                    case.name,
                    got[1]
                );
                if norm >= 1e-3 * peak {
                    let d = (f64::from(got[1]) - phase).rem_euclid(1.0);
                    phase_err = phase_err.max(d.min(1.0 - d));
                }
            }
            eprintln!(
                "{} {magnitude:?}: magnitude {mag_err:e}, phase {phase_err:e} turns",
                case.name
            );
            assert!(
                mag_err <= 1e-4 && phase_err <= 1e-4,
                "{}: {mag_err} {phase_err}",
                case.name
            );
        }
    }
}

#[test]
fn iq_conversion_matches_xwr_exactly() {
    let meta = meta();
    let (_, raw) = load::<i16>(meta["iq"]["frames"].as_str().unwrap());
    let (_, want) = load::<Complex32>(meta["iq"]["iq"].as_str().unwrap());
    // int16 → float32 is exact, so the conversion must agree bit for bit.
    assert_eq!(iq_from_iiqq(&raw).unwrap(), want);
}

/// The same processor, with the frame read with I and Q swapped (OpenRadar's convention):
/// the metric must reject it.
#[test]
fn golden_comparison_catches_an_iq_swap() {
    let case = cases().into_iter().find(|c| c.name == "grt").unwrap();
    let [chirps, samples] = case.frame_shape;
    let mut p = Processor::new(chirps, samples, &case.config).unwrap();
    let swapped: Vec<Complex32> = iq_from_iiqq(&case.frames[0])
        .unwrap()
        .iter()
        .map(|z| Complex32::new(z.im, z.re))
        .collect();
    let e = compare(&spectrum(&mut p, &swapped), &case.spectra[0]);
    eprintln!("I/Q swapped: {e:?}");
    assert!(e.rel_to_peak > 0.1, "{e:?}");
}

/// Each window, left out in turn from the windowed case, must be rejected.
#[test]
fn golden_comparison_catches_a_missing_window() {
    let case = cases().into_iter().find(|c| c.name == "hann_az16").unwrap();
    let [chirps, samples] = case.frame_shape;
    let iq = iq_from_iiqq(&case.frames[0]).unwrap();
    let c = case.config;
    let without = [
        Config {
            range: AxisOptions {
                window: false,
                ..c.range
            },
            ..c
        },
        Config {
            doppler: AxisOptions {
                window: false,
                ..c.doppler
            },
            ..c
        },
        Config {
            azimuth: AxisOptions {
                window: false,
                ..c.azimuth
            },
            ..c
        },
    ];
    for config in without {
        let mut p = Processor::new(chirps, samples, &config).unwrap();
        let e = compare(&spectrum(&mut p, &iq), &case.spectra[0]);
        eprintln!("{config:?}: {e:?}");
        assert!(e.rel_to_peak > 0.1, "{config:?}: {e:?}");
    }
}

/// Undoing one fftshift at a time (Doppler, elevation, azimuth), or shifting range, must each
/// be rejected.
#[test]
fn golden_comparison_catches_a_wrong_fftshift() {
    let case = cases().into_iter().find(|c| c.name == "grt").unwrap();
    let [chirps, samples] = case.frame_shape;
    let mut p = Processor::new(chirps, samples, &case.config).unwrap();
    let got = spectrum(&mut p, &iq_from_iiqq(&case.frames[0]).unwrap());
    let [d, e, a, r] = p.output_shape();
    let dims = [d, e, a, r];
    for axis in 0..4 {
        let roll = dims[axis] / 2;
        let mut rolled = vec![Complex32::ZERO; got.len()];
        for (i, &z) in got.iter().enumerate() {
            let mut idx = [i / (e * a * r), i / (a * r) % e, i / r % a, i % r];
            idx[axis] = (idx[axis] + roll) % dims[axis];
            rolled[((idx[0] * e + idx[1]) * a + idx[2]) * r + idx[3]] = z;
        }
        let err = compare(&rolled, &case.spectra[0]);
        eprintln!("axis {axis} rolled by {roll}: {err:?}");
        assert!(err.rel_to_peak > 0.1, "axis {axis}: {err:?}");
    }
}
