//! The order of I and Q words in a raw frame, which the radar's ADC buffer configuration
//! decides, not the capture card.
//!
//! The DCA1000 records the two LVDS lanes interleaved, each group of four int16 holding two
//! complex samples. Which half holds the I words depends on the radar's sample swap:
//! - [`LaneOrder::QFirst`], `Q0 Q1 I0 I1`: the `MSB_LSB_IQ` swap the mmWave SDK CLI
//!   profiles (`adcbufCfg … 1 …`) configure, so what red-rover and xwr record, and what this
//!   project's simulator and fake card produce (see `gradeflow_fft::iq_from_iiqq`);
//! - [`LaneOrder::IFirst`], `I0 I1 Q0 Q1`: what mmWave Studio configures and writes to its
//!   `_Raw_0.bin` files, as TI's DCA1000 user's guide and `readDCA1000.m` ("2I is followed
//!   by 2Q") describe for the xWR16xx/18xx.
//!
//! Decoding with the wrong order yields `j·conj(z)`: every range, Doppler and angle bin
//! mirrored, with nothing to tell it apart from a real scene.

use gradeflow_fft::{Complex32, FftError, iq_from_iiqq_into};

/// Which words of each group of four hold I, and which Q.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneOrder {
    /// `Q0 Q1 I0 I1` (mmWave SDK CLI profiles, red-rover, xwr, this project's simulator).
    QFirst,
    /// `I0 I1 Q0 Q1` (mmWave Studio).
    IFirst,
}

impl LaneOrder {
    /// The names a node param takes.
    pub const NAMES: [&str; 2] = ["q_first", "i_first"];

    /// The order a node param names (one of [`Self::NAMES`]).
    pub fn from_name(name: &str) -> Option<LaneOrder> {
        match name {
            "q_first" => Some(LaneOrder::QFirst),
            "i_first" => Some(LaneOrder::IFirst),
            _ => None,
        }
    }

    /// Complex samples from `raw` int16 words in this order, into `raw.len() / 2` elements.
    pub fn to_complex(self, raw: &[i16], out: &mut [Complex32]) -> Result<(), FftError> {
        match self {
            LaneOrder::QFirst => iq_from_iiqq_into(raw, out),
            LaneOrder::IFirst => {
                if !raw.len().is_multiple_of(4) {
                    return Err(FftError::IiqqLength(raw.len()));
                }
                if out.len() != raw.len() / 2 {
                    return Err(FftError::Length {
                        what: "complex output of an I-first frame",
                        expected: raw.len() / 2,
                        got: out.len(),
                    });
                }
                for (x, z) in raw.chunks_exact(4).zip(out.chunks_exact_mut(2)) {
                    z[0] = Complex32::new(f32::from(x[0]), f32::from(x[2]));
                    z[1] = Complex32::new(f32::from(x[1]), f32::from(x[3]));
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The words a card would deliver for `z` in either order, written out independently
    /// of the decoder.
    fn words(z: &[(i16, i16)], order: LaneOrder) -> Vec<i16> {
        z.chunks_exact(2)
            .flat_map(|p| {
                let ((i0, q0), (i1, q1)) = (p[0], p[1]);
                match order {
                    LaneOrder::QFirst => [q0, q1, i0, i1],
                    LaneOrder::IFirst => [i0, i1, q0, q1],
                }
            })
            .collect()
    }

    #[test]
    fn the_same_samples_in_either_lane_order_decode_to_the_same_complex_values() {
        let z: Vec<(i16, i16)> = (0..64i16)
            .map(|k| (k * 997 - 30000, i16::MAX - k * 509))
            .chain([(i16::MIN, i16::MAX), (i16::MAX, i16::MIN)])
            .collect();
        let want: Vec<Complex32> = z
            .iter()
            .map(|&(i, q)| Complex32::new(f32::from(i), f32::from(q)))
            .collect();
        for order in [LaneOrder::QFirst, LaneOrder::IFirst] {
            let mut got = vec![Complex32::ZERO; z.len()];
            order.to_complex(&words(&z, order), &mut got).unwrap();
            assert_eq!(got, want, "{order:?}");
        }
        // And they differ: the wrong order would not go unnoticed by this test.
        let mut wrong = vec![Complex32::ZERO; z.len()];
        LaneOrder::IFirst
            .to_complex(&words(&z, LaneOrder::QFirst), &mut wrong)
            .unwrap();
        assert_ne!(wrong, want);
    }

    #[test]
    fn names_and_bad_lengths() {
        for name in LaneOrder::NAMES {
            assert!(LaneOrder::from_name(name).is_some(), "{name}");
        }
        assert_eq!(LaneOrder::from_name("iq"), None);
        let mut out = [Complex32::ZERO; 2];
        assert_eq!(
            LaneOrder::IFirst.to_complex(&[0; 6], &mut out[..1]),
            Err(FftError::IiqqLength(6))
        );
        assert!(
            LaneOrder::IFirst
                .to_complex(&[0; 4], &mut out[..1])
                .is_err()
        );
    }
}
