//! Per-building variation of the radar's gain and noise floor.
//!
//! Real recordings differ in amplitude scale from unit to unit and day to day: TX power and
//! RX gain calibration, the radome, the mounting and the temperature move the gain by a
//! few dB, and the noise figure, the temperature and interference move the noise floor by
//! as much. A simulator with one fixed scale lets a model learn absolute amplitudes, so
//! each building draws both from its seed: independent and uniform within
//! ±[`SPREAD_DB`] (3 dB: a factor of 1.4 in amplitude, 2 in power).

use crate::sim::SimParams;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Largest deviation of the gain and of the noise floor from the nominal, dB.
pub const SPREAD_DB: f64 = 3.0;

/// How far one building's radar is from the nominal gain and noise floor, dB.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnitVariation {
    /// Gain relative to the nominal, dB (power: amplitudes scale by 10^(dB/20)).
    pub gain_db: f64,
    /// Noise floor relative to the nominal, dB (power).
    pub noise_db: f64,
}

impl UnitVariation {
    /// The variation of the building with seed `building`: the same seed always draws
    /// the same.
    pub fn draw(building: u64) -> UnitVariation {
        let mut rng = Pcg64Mcg::seed_from_u64(building ^ 0x6A1B_5CA1_E000_0001);
        UnitVariation {
            gain_db: rng.random_range(-SPREAD_DB..=SPREAD_DB),
            noise_db: rng.random_range(-SPREAD_DB..=SPREAD_DB),
        }
    }

    /// `nominal` with this gain and noise floor.
    pub fn apply(&self, nominal: &SimParams) -> SimParams {
        SimParams {
            gain: nominal.gain * 10f64.powf(self.gain_db / 20.0),
            noise: nominal.noise * 10f64.powf(self.noise_db / 20.0),
            ..nominal.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_within_the_spread_and_differ_between_buildings() {
        assert_eq!(UnitVariation::draw(7), UnitVariation::draw(7));
        let draws: Vec<UnitVariation> = (0..200).map(UnitVariation::draw).collect();
        for v in &draws {
            assert!(v.gain_db.abs() <= SPREAD_DB && v.noise_db.abs() <= SPREAD_DB);
        }
        // Spread over the range, not stuck at one value.
        let (lo, hi) = draws.iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| {
            (lo.min(v.noise_db), hi.max(v.noise_db))
        });
        assert!(
            lo < -2.5 && hi > 2.5,
            "noise draws span {lo:.2}..{hi:.2} dB"
        );
        let v = UnitVariation {
            gain_db: 6.0,
            noise_db: -20.0,
        };
        let p = v.apply(&SimParams::default());
        assert!((p.gain / SimParams::default().gain - 10f64.powf(0.3)).abs() < 1e-9);
        assert!((p.noise / SimParams::default().noise - 0.1).abs() < 1e-12);
    }
}
