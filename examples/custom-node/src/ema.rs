//! The filter itself, apart from the node, so it is tested in-process without iceoryx2.

/// An exponential moving average per pixel of a depth image whose missing pixels are NaN
/// (the radar saw no return there).
///
/// A missing pixel keeps its last estimate for `hold_frames` frames, so a return that
/// flickers does not punch holes into the output; after that it is missing again, so a
/// surface that went away does not linger for ever.
pub struct Ema {
    alpha: f32,
    hold_frames: u32,
    estimate: Vec<f32>,
    /// Consecutive frames without a return, per pixel.
    missing_for: Vec<u32>,
}

impl Ema {
    /// A filter for images of `pixels` pixels; `alpha` is the weight of the newest frame
    /// (1: no smoothing). The node's contract keeps `alpha` within (0, 1].
    pub fn new(pixels: usize, alpha: f32, hold_frames: u32) -> Ema {
        Ema {
            alpha,
            hold_frames,
            estimate: vec![f32::NAN; pixels],
            missing_for: vec![0; pixels],
        }
    }

    /// Pixels per image this filter was made for.
    pub fn pixels(&self) -> usize {
        self.estimate.len()
    }

    /// Fold `frame` into the estimate and write the estimate to `out`. Both must have
    /// [`pixels`](Self::pixels) elements.
    pub fn update(&mut self, frame: &[f32], out: &mut [f32]) {
        let pixels = self
            .estimate
            .iter_mut()
            .zip(&mut self.missing_for)
            .zip(frame.iter().zip(out));
        for ((estimate, missing_for), (&x, out)) in pixels {
            if x.is_finite() {
                *estimate = if estimate.is_nan() {
                    x
                } else {
                    *estimate + self.alpha * (x - *estimate)
                };
                *missing_for = 0;
            } else {
                *missing_for = missing_for.saturating_add(1);
                if *missing_for > self.hold_frames {
                    *estimate = f32::NAN;
                }
            }
            *out = *estimate;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Ema;

    fn step(ema: &mut Ema, frame: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; frame.len()];
        ema.update(frame, &mut out);
        out
    }

    #[test]
    fn the_first_return_is_taken_as_it_is_and_later_ones_are_blended() {
        let mut ema = Ema::new(2, 0.25, 0);
        assert_eq!(step(&mut ema, &[4.0, 8.0]), [4.0, 8.0]);
        assert_eq!(step(&mut ema, &[8.0, 8.0]), [5.0, 8.0]);
        assert_eq!(step(&mut ema, &[8.0, 0.0]), [5.75, 6.0]);
    }

    #[test]
    fn alpha_one_passes_frames_through() {
        let mut ema = Ema::new(3, 1.0, 0);
        step(&mut ema, &[1.0, 2.0, 3.0]);
        assert_eq!(step(&mut ema, &[7.0, 5.0, 9.0]), [7.0, 5.0, 9.0]);
    }

    #[test]
    fn a_missing_pixel_holds_its_estimate_for_hold_frames_then_is_missing() {
        let mut ema = Ema::new(1, 0.5, 2);
        assert_eq!(step(&mut ema, &[3.0]), [3.0]);
        assert_eq!(step(&mut ema, &[f32::NAN]), [3.0]);
        assert_eq!(step(&mut ema, &[f32::INFINITY]), [3.0]);
        assert!(step(&mut ema, &[f32::NAN])[0].is_nan());
        // A return after the hold starts afresh instead of blending with the forgotten one.
        assert_eq!(step(&mut ema, &[9.0]), [9.0]);
    }

    #[test]
    fn a_pixel_never_seen_stays_missing() {
        let mut ema = Ema::new(2, 0.5, 10);
        assert!(step(&mut ema, &[f32::NAN, 1.0])[0].is_nan());
        assert!(step(&mut ema, &[f32::NAN, 1.0])[0].is_nan());
    }
}
