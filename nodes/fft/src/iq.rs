//! The DCA1000 capture card's int16 layout to complex samples.
//!
//! The AWR1843 streams 16-bit complex samples over two LVDS lanes, one carrying even and the
//! other odd samples, with the `MSB_LSB_IQ` sample swap: on the little-endian wire each group
//! of four int16 is `Q0 Q1 I0 I1`. So complex sample `z[2k] = x[4k+2] + j·x[4k]` and
//! `z[2k+1] = x[4k+3] + j·x[4k+1]`: the real part comes from the I words, the imaginary from
//! the Q words. Reading it the other way round (as OpenRadar does) yields `j·conj(z)`, which
//! mirrors every range, Doppler and angle bin.

use crate::{Complex32, FftError};

/// Complex samples from IIQQ int16 data (see the module docs for the layout).
///
/// `raw` is a whole frame (or any run of whole rows) in row-major order; its last axis, like
/// the total, must hold a multiple of 4 values, which the DCA1000 format guarantees. The
/// result has half as many elements: int16 `[.., 2N]` becomes complex `[.., N]`.
pub fn iq_from_iiqq(raw: &[i16]) -> Result<Vec<Complex32>, FftError> {
    let mut out = vec![Complex32::ZERO; raw.len() / 2];
    iq_from_iiqq_into(raw, &mut out)?;
    Ok(out)
}

/// [`iq_from_iiqq`] into a caller's buffer of `raw.len() / 2` elements, for a per-frame loop
/// that must not allocate.
pub fn iq_from_iiqq_into(raw: &[i16], out: &mut [Complex32]) -> Result<(), FftError> {
    if !raw.len().is_multiple_of(4) {
        return Err(FftError::IiqqLength(raw.len()));
    }
    if out.len() != raw.len() / 2 {
        return Err(FftError::Length {
            what: "complex output of iq_from_iiqq",
            expected: raw.len() / 2,
            got: out.len(),
        });
    }
    for (x, z) in raw.chunks_exact(4).zip(out.chunks_exact_mut(2)) {
        z[0] = Complex32::new(f32::from(x[2]), f32::from(x[0]));
        z[1] = Complex32::new(f32::from(x[3]), f32::from(x[1]));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_map_to_i_and_q() {
        // Q0 Q1 I0 I1 Q2 Q3 I2 I3
        let raw = [10, 11, 20, 21, 30, 31, 40, 41];
        let z = iq_from_iiqq(&raw).unwrap();
        let want = [
            Complex32::new(20.0, 10.0),
            Complex32::new(21.0, 11.0),
            Complex32::new(40.0, 30.0),
            Complex32::new(41.0, 31.0),
        ];
        assert_eq!(z, want);
    }

    #[test]
    fn extremes_are_exact() {
        let raw = [i16::MIN, i16::MAX, i16::MAX, i16::MIN];
        let z = iq_from_iiqq(&raw).unwrap();
        assert_eq!(z[0], Complex32::new(32767.0, -32768.0));
        assert_eq!(z[1], Complex32::new(-32768.0, 32767.0));
    }

    #[test]
    fn bad_lengths_are_errors() {
        assert_eq!(iq_from_iiqq(&[0; 6]), Err(FftError::IiqqLength(6)));
        let mut out = [Complex32::ZERO; 3];
        assert!(matches!(
            iq_from_iiqq_into(&[0; 8], &mut out),
            Err(FftError::Length {
                expected: 4,
                got: 3,
                ..
            })
        ));
        assert_eq!(iq_from_iiqq(&[]), Ok(vec![]));
    }
}
