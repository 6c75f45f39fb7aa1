//! FMCW chirp configuration and the IWR1843 virtual array.

/// Speed of light in m/s.
pub const C: f64 = 299_792_458.0;

/// One TDM-MIMO FMCW frame configuration, in the units TI's mmWave profile uses.
#[derive(Debug, Clone, PartialEq)]
pub struct FmcwConfig {
    /// Chirp start frequency in Hz.
    pub start_hz: f64,
    /// Frequency slope in Hz/s.
    pub slope_hz_per_s: f64,
    /// Complex ADC sample rate in samples/s.
    pub sample_rate: f64,
    /// ADC samples per chirp (fast time).
    pub samples: usize,
    /// Chirp loops per frame (slow time); each loop fires every TX once.
    pub loops: usize,
    /// Transmitters, fired one after another in each loop (TDM-MIMO).
    pub tx: usize,
    /// Receivers, all sampled at once.
    pub rx: usize,
    /// Idle time before each chirp in s.
    pub idle_s: f64,
    /// Ramp end time in s.
    pub ramp_end_s: f64,
    /// Delay from ramp start to the first ADC sample in s.
    pub adc_start_s: f64,
}

impl FmcwConfig {
    /// The GRT indoor configuration (red-rover `grt-i`): 77 GHz, 256 samples at 5 Msps,
    /// 67.012 MHz/µs, 64 loops, 3-TX TDM, 4 RX; 4.37 cm range bins to 11.2 m, ±1.2 m/s.
    pub fn grt_indoor() -> FmcwConfig {
        FmcwConfig {
            start_hz: 77e9,
            slope_hz_per_s: 67.012e12,
            sample_rate: 5e6,
            samples: 256,
            loops: 64,
            tx: 3,
            rx: 4,
            idle_s: 200e-6,
            ramp_end_s: 59e-6,
            adc_start_s: 5.7e-6,
        }
    }

    /// An outdoor profile like red-rover's: 33.5 MHz/µs, so 8.74 cm range bins reaching
    /// 22.4 m, twice GRT indoor's. Only the slope and the bin size are red-rover's figures;
    /// the rest is GRT indoor's (256 samples at 5 Msps, 64 loops of 3 TX, 4 RX, the same
    /// chirp timing), which keeps the frame, and so the node's output, the same shape, and
    /// the Doppler axis the same (±1.2 m/s). At the lower slope the 59 µs ramp sweeps
    /// 1.98 GHz, well inside the 77–81 GHz band.
    pub fn rover_outdoor() -> FmcwConfig {
        FmcwConfig {
            slope_hz_per_s: 33.5e12,
            ..FmcwConfig::grt_indoor()
        }
    }

    /// The profiles a node can be configured with, by name.
    pub const PROFILES: [&str; 2] = ["grt_indoor", "rover_outdoor"];

    /// The profile called `name` (one of [`Self::PROFILES`]).
    pub fn profile(name: &str) -> Option<FmcwConfig> {
        match name {
            "grt_indoor" => Some(FmcwConfig::grt_indoor()),
            "rover_outdoor" => Some(FmcwConfig::rover_outdoor()),
            _ => None,
        }
    }

    /// Swept bandwidth while sampling, in Hz.
    pub fn bandwidth(&self) -> f64 {
        self.slope_hz_per_s * self.samples as f64 / self.sample_rate
    }

    /// Range bin size in metres, c / 2B.
    pub fn range_resolution(&self) -> f64 {
        C / (2.0 * self.bandwidth())
    }

    /// Unambiguous range with complex sampling: every bin is a positive range.
    pub fn max_range(&self) -> f64 {
        self.samples as f64 * self.range_resolution()
    }

    /// Time between the starts of consecutive chirps (one TX slot).
    pub fn slot_s(&self) -> f64 {
        self.idle_s + self.ramp_end_s
    }

    /// Time between chirps of the same TX.
    pub fn loop_s(&self) -> f64 {
        self.tx as f64 * self.slot_s()
    }

    /// Carrier frequency at the middle of the sampling window, used for phase rates.
    pub fn centre_hz(&self) -> f64 {
        self.start_hz
            + self.slope_hz_per_s
                * (self.adc_start_s + 0.5 * self.samples as f64 / self.sample_rate)
    }

    /// Wavelength at [`centre_hz`](Self::centre_hz), in metres.
    pub fn wavelength(&self) -> f64 {
        C / self.centre_hz()
    }

    /// Doppler bin size in m/s: λ / (2 · loops · loop time).
    pub fn velocity_resolution(&self) -> f64 {
        self.wavelength() / (2.0 * self.loops as f64 * self.loop_s())
    }

    /// Largest unambiguous radial speed in m/s, λ / (4 · loop time).
    pub fn max_velocity(&self) -> f64 {
        self.wavelength() / (4.0 * self.loop_s())
    }

    /// Beat frequency of a target at `range` metres.
    pub fn beat_hz(&self, range: f64) -> f64 {
        2.0 * self.slope_hz_per_s * range / C
    }

    /// Shape of a raw frame: `[chirps (loops), tx, rx, samples]`.
    pub fn frame_shape(&self) -> [usize; 4] {
        [self.loops, self.tx, self.rx, self.samples]
    }
}

/// Where the IWR1843BOOST's virtual element `(tx, rx)` sits, as `(row, column)` of the
/// 2×8 virtual grid that xwr uses: row 0 holds TX2·RX1–4 at columns 2–5 (TX2 is λ/2 higher),
/// row 1 holds TX1·RX1–4 at columns 0–3 and TX3·RX1–4 at columns 4–7.
pub fn virtual_element(tx: usize, rx: usize) -> (usize, usize) {
    match tx {
        0 => (1, rx),
        1 => (0, 2 + rx),
        _ => (1, 4 + rx),
    }
}

/// Phase (radians) at virtual element `(tx, rx)` for a far target in direction
/// `(u, w) = (sin az · cos el, sin el)`, with az positive to the right and el positive up.
///
/// In the image order of xwr's spectrum, a higher azimuth bin points right and a higher
/// elevation bin points down: the grid's columns run right-to-left and its rows top to
/// bottom, half a wavelength apart, so the path to a target grows by (col·u + row·w)·λ/2.
pub fn element_phase(tx: usize, rx: usize, u: f64, w: f64) -> f64 {
    let (row, col) = virtual_element(tx, rx);
    std::f64::consts::PI * (col as f64 * u + row as f64 * w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grt_indoor_derived_quantities_match_the_published_ones() {
        let c = FmcwConfig::grt_indoor();
        assert!((c.bandwidth() / 1e9 - 3.43).abs() < 0.01);
        assert!((c.range_resolution() * 100.0 - 4.37).abs() < 0.01);
        assert!((c.max_range() - 11.18).abs() < 0.01);
        assert!((c.velocity_resolution() * 100.0 - 3.8).abs() < 0.1);
        assert!((c.max_velocity() - 1.22).abs() < 0.02);
    }

    #[test]
    fn rover_outdoor_has_8_7_cm_bins_and_the_frame_shape_of_every_profile() {
        let c = FmcwConfig::profile("rover_outdoor").unwrap();
        assert!((c.slope_hz_per_s / 1e12 - 33.5).abs() < 1e-9);
        assert!((c.range_resolution() * 100.0 - 8.74).abs() < 0.01);
        assert!((c.max_range() - 22.37).abs() < 0.01);
        assert!(c.ramp_end_s * c.slope_hz_per_s < 4e9, "inside 77-81 GHz");
        for name in FmcwConfig::PROFILES {
            let p = FmcwConfig::profile(name).unwrap();
            assert_eq!(
                p.frame_shape(),
                FmcwConfig::grt_indoor().frame_shape(),
                "{name}"
            );
        }
        assert_eq!(FmcwConfig::profile("grt-indoor"), None);
    }

    #[test]
    fn virtual_array_fills_twelve_distinct_cells() {
        let mut cells: Vec<(usize, usize)> = (0..3)
            .flat_map(|t| (0..4).map(move |r| virtual_element(t, r)))
            .collect();
        cells.sort();
        cells.dedup();
        assert_eq!(cells.len(), 12);
        assert!(cells.iter().all(|&(row, col)| row < 2 && col < 8));
    }
}
