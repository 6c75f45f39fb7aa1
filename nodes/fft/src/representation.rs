//! The real tensor the node publishes: `[.., 2]` with channel 0 the scaled magnitude and
//! channel 1 the phase in turns, `(atan2(im, re) mod 2π) / 2π ∈ [0, 1)`.
//!
//! A GRT frame has 262,144 spectrum cells; a libm `atan2f` per cell would cost about as
//! much as all the FFTs together, so the phase uses a branch-free polynomial that the
//! compiler vectorises, accurate to 1e-7 turns (6e-7 rad): the polynomial is good to 2.6e-8
//! turns, its evaluation and the unfolding round, and float32 steps are 6e-8 apart just
//! below 1.

use crate::{Complex32, FftError};

/// How the magnitude channel is scaled.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Magnitude {
    /// `scale · |X|`: the GRADE paper's wording (the default).
    #[default]
    Linear,
    /// `scale · sqrt(|X|)`: GRT's `sqrt(1e-6 · |X|)` is this with scale 1e-3, compressing
    /// the dynamic range of strong reflectors.
    Sqrt,
}

impl Magnitude {
    /// `"linear"` or `"sqrt"`, as the node's `magnitude` param spells them.
    pub fn from_name(name: &str) -> Option<Magnitude> {
        match name {
            "linear" => Some(Magnitude::Linear),
            "sqrt" => Some(Magnitude::Sqrt),
            _ => None,
        }
    }
}

/// Magnitude-and-phase representation of a complex spectrum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Representation {
    /// Magnitude scaling.
    pub magnitude: Magnitude,
    /// Multiplies the magnitude channel (after the square root for [`Magnitude::Sqrt`]).
    pub scale: f32,
}

impl Default for Representation {
    /// Linear magnitude × 1e-3, GRADE's input.
    fn default() -> Self {
        Representation {
            magnitude: Magnitude::Linear,
            scale: 1e-3,
        }
    }
}

impl Representation {
    /// Write `spectrum` (any shape) as `[.., 2]` into `out`, which must hold two values per
    /// complex element.
    ///
    /// The magnitude is `sqrt(re² + im²)` without `hypot`'s overflow guard, which would
    /// stop vectorisation: the square overflows only above 1.8e19, while int16 ADC samples
    /// through every FFT and window here stay below 1e11.
    pub fn write(&self, spectrum: &[Complex32], out: &mut [f32]) -> Result<(), FftError> {
        let (pairs, rest) = out.as_chunks_mut::<2>();
        if pairs.len() != spectrum.len() || !rest.is_empty() {
            return Err(FftError::Length {
                what: "representation [.., 2]",
                expected: 2 * spectrum.len(),
                got: out.len(),
            });
        }
        self.write_pairs(spectrum, pairs);
        Ok(())
    }

    /// [`write`](Self::write) for slices of equal length, as the processor hands them over:
    /// eight values at a time with AVX2 where the CPU has it, the rest portably.
    pub(crate) fn write_pairs(&self, spectrum: &[Complex32], out: &mut [[f32; 2]]) {
        #[cfg(target_arch = "x86_64")]
        let (spectrum, out) = if crate::avx2::available() {
            let done = spectrum.len().min(out.len()) / 8 * 8;
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            unsafe { crate::avx2::represent(self, &spectrum[..done], &mut out[..done]) };
            (&spectrum[done..], &mut out[done..])
        } else {
            (spectrum, out)
        };
        self.write_portable(spectrum, out);
    }

    fn write_portable(&self, spectrum: &[Complex32], out: &mut [[f32; 2]]) {
        let scale = self.scale;
        match self.magnitude {
            Magnitude::Linear => fill(spectrum, out, |m| m * scale),
            Magnitude::Sqrt => fill(spectrum, out, |m| m.sqrt() * scale),
        }
    }
}

/// One loop per magnitude function, so each monomorphised copy vectorises on its own.
#[inline(always)]
fn fill(spectrum: &[Complex32], out: &mut [[f32; 2]], magnitude: impl Fn(f32) -> f32) {
    for (z, o) in spectrum.iter().zip(out) {
        *o = [
            magnitude((z.re * z.re + z.im * z.im).sqrt()),
            phase_turns(z.re, z.im),
        ];
    }
}

/// `atan(t) / 2π ≈ t · P(t²)` on `[0, 1]`: a degree-15 odd polynomial fitted for us by
/// Lawson-reweighted least squares (near minimax), max error 2.6e-8 turns in f32; the
/// literals are the fitted values rounded to f32.
pub(crate) const ATAN_TURNS: [f32; 8] = [
    1.591_548_3e-1,
    -5.304_612_2e-2,
    3.174_594_4e-2,
    -2.213_627_1e-2,
    1.534_603_4e-2,
    -8.898_724e-3,
    3.479_598e-3,
    -6.453_044_5e-4,
];

/// `(atan2(im, re) mod 2π) / 2π`, in `[0, 1)`: the angle is reduced to the first octant
/// (`t = min/max ∈ [0, 1]`), evaluated by [`ATAN_TURNS`], then unfolded by selects rather
/// than branches so the loop vectorises. `0 + 0j` has phase 0, like numpy's `angle`.
#[inline(always)]
fn phase_turns(re: f32, im: f32) -> f32 {
    let (x, y) = (re.abs(), im.abs());
    let (lo, hi) = (x.min(y), x.max(y));
    let t = if hi > 0.0 { lo / hi } else { 0.0 };
    // Estrin's scheme: four independent pairs, then two levels, instead of Horner's chain
    // of eight dependent multiply-adds; the loop is latency-bound otherwise.
    let c = ATAN_TURNS;
    let s = t * t;
    let s2 = s * s;
    let s4 = s2 * s2;
    let p01 = c[0] + c[1] * s;
    let p23 = c[2] + c[3] * s;
    let p45 = c[4] + c[5] * s;
    let p67 = c[6] + c[7] * s;
    let p = (p01 + p23 * s2) + (p45 + p67 * s2) * s4;
    let mut turns = p * t;
    if y > x {
        turns = 0.25 - turns;
    }
    if re < 0.0 {
        turns = 0.5 - turns;
    }
    if im < 0.0 {
        turns = 1.0 - turns;
    }
    // A tiny negative angle rounds 1 - ε up to 1.0, which is phase 0.
    if turns >= 1.0 { 0.0 } else { turns }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    fn reference(re: f32, im: f32) -> f64 {
        f64::from(im).atan2(f64::from(re)).rem_euclid(TAU) / TAU
    }

    /// Distance on the unit circle in turns, so 0.9999999 and 0 are close.
    fn circular(a: f64, b: f64) -> f64 {
        let d = (a - b).rem_euclid(1.0);
        d.min(1.0 - d)
    }

    #[test]
    fn phase_matches_atan2_all_round() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let angle = TAU * f64::from(i) / 200_000.0;
            for radius in [1e-3f64, 1.0, 3.7e4, 1e10] {
                let (re, im) = ((radius * angle.cos()) as f32, (radius * angle.sin()) as f32);
                let p = phase_turns(re, im);
                assert!((0.0..1.0).contains(&p), "{p} for {re}+{im}j");
                worst = worst.max(circular(f64::from(p), reference(re, im)));
            }
        }
        // One float32 step just below 1.0 is 2^-24 = 5.96e-8; measured 6.5e-8.
        assert!(worst < 1e-7, "max error {worst} turns");
    }

    #[test]
    fn phase_on_the_axes_and_at_zero() {
        assert_eq!(phase_turns(0.0, 0.0), 0.0);
        assert_eq!(phase_turns(-0.0, -0.0), 0.0);
        assert_eq!(phase_turns(1.0, 0.0), 0.0);
        assert_eq!(phase_turns(1.0, -0.0), 0.0);
        assert_eq!(phase_turns(0.0, 2.0), 0.25);
        assert_eq!(phase_turns(-3.0, 0.0), 0.5);
        assert_eq!(phase_turns(-3.0, -0.0), 0.5);
        assert_eq!(phase_turns(0.0, -2.0), 0.75);
        // Just below the positive real axis: phase wraps to 0, never reaches 1.
        assert_eq!(phase_turns(1.0, -1e-9), 0.0);
    }

    #[test]
    fn magnitude_scaling() {
        let z = [Complex32::new(3.0e3, -4.0e3), Complex32::new(0.0, 0.0)];
        let mut out = [0.0f32; 4];
        Representation::default().write(&z, &mut out).unwrap();
        assert_eq!(out[0], 5.0);
        assert!((out[1] - (1.0 - 0.1475836)).abs() < 1e-6, "{}", out[1]);
        assert_eq!(&out[2..], &[0.0, 0.0]);
        let sqrt = Representation {
            magnitude: Magnitude::Sqrt,
            scale: 1e-3,
        };
        sqrt.write(&z, &mut out).unwrap();
        assert!((out[0] - 5.0e3f32.sqrt() * 1e-3).abs() < 1e-7);
    }

    #[test]
    fn wrong_output_length_is_an_error() {
        let z = [Complex32::ZERO; 3];
        for len in [0, 5, 7] {
            let mut out = vec![0.0; len];
            assert!(Representation::default().write(&z, &mut out).is_err());
        }
    }

    #[test]
    fn non_finite_values_do_not_panic() {
        let z = [
            Complex32::new(f32::NAN, 1.0),
            Complex32::new(f32::INFINITY, f32::INFINITY),
            Complex32::new(f32::NEG_INFINITY, 0.0),
        ];
        let mut out = [0.0f32; 6];
        Representation::default().write(&z, &mut out).unwrap();
        assert!(out[0].is_nan());
        assert_eq!(out[5], 0.5);
    }

    /// The AVX2 kernel (8 values at a time, where the CPU has it) against the portable loop,
    /// special values included.
    #[test]
    fn vector_and_portable_paths_agree() {
        let mut z: Vec<Complex32> = (0..1003)
            .map(|i| {
                let i = i as f32;
                Complex32::new(
                    (i * 0.37).sin() * 10f32.powf(i % 9.0 - 2.0),
                    (i * 0.71).cos() * 3e4,
                )
            })
            .collect();
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e-30,
        ];
        for (i, (&re, &im)) in special
            .iter()
            .flat_map(|a| special.iter().map(move |b| (a, b)))
            .enumerate()
        {
            z[i] = Complex32::new(re, im);
        }
        for repr in [
            Representation::default(),
            Representation {
                magnitude: Magnitude::Sqrt,
                scale: 2.5,
            },
        ] {
            let (mut fast, mut portable) = (vec![0f32; 2 * z.len()], vec![[0f32; 2]; z.len()]);
            repr.write(&z, &mut fast).unwrap();
            repr.write_portable(&z, &mut portable);
            for (i, (f, p)) in fast.chunks_exact(2).zip(&portable).enumerate() {
                let same_mag = f[0] == p[0] || (f[0] - p[0]).abs() <= 1e-6 * p[0].abs();
                assert!(
                    same_mag || (f[0].is_nan() && p[0].is_nan()),
                    "{i} {}: {f:?} vs {p:?}",
                    z[i]
                );
                let d = (f[1] - p[1]).abs();
                assert!(
                    d.min(1.0 - d) <= 1e-7 || (f[1].is_nan() && p[1].is_nan()),
                    "{i} {}: {f:?} vs {p:?}",
                    z[i]
                );
            }
        }
    }

    #[test]
    fn names() {
        assert_eq!(Magnitude::from_name("linear"), Some(Magnitude::Linear));
        assert_eq!(Magnitude::from_name("sqrt"), Some(Magnitude::Sqrt));
        assert_eq!(Magnitude::from_name("log"), None);
    }
}
