//! The classical baseline: radar frame → sparse point cloud → depth image.
//!
//! 1. The spectrum (`gradeflow_fft::Processor`, Hann-windowed in range and Doppler), and the
//!    range–Doppler power summed over the virtual array.
//! 2. Peak grouping (local maxima only) and CFAR on that power: cell-averaging (CA) or smallest-of (CASO, as xwr's), along range
//!    and along Doppler (circular); a cell must pass both. The first and last range bins
//!    (the rig's self-return and the band edge) are skipped.
//! 3. For each detection, the 12 virtual elements are recovered from the 2 × 8 angle
//!    spectrum, compensated for the TDM Doppler phase between TX slots; azimuth is the
//!    arg-max of a zero-padded FFT over the 8-element row, elevation the phase between the
//!    two rows where they overlap.
//! 4. The points are projected into the camera's depth grid (z-depth in metres, nearest
//!    return per pixel), optionally splatted and hole-filled: the same depth contract as the
//!    learned models, so the node can stand in for them.
//!
//! The `gradeflow-cfar-depth` node is [`contract`] and [`run`] (the `node` module), which
//! `main` runs and `tests/in_process.rs` runs in the test process.

#![warn(missing_docs)]

mod node;

pub use node::{CfarDepthParams, contract, run};

use gradeflow_fft::{AxisOptions, Complex32, Config, Processor};
use gradeflow_radar::FmcwConfig;
use std::f32::consts::PI;

/// How the noise level around a cell is estimated from its training cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CfarKind {
    /// The mean of both sides (CA-CFAR).
    CellAveraging,
    /// The smaller of the two sides' means (CASO-CFAR, xwr's): a weak target next to a
    /// strong clutter edge still passes.
    SmallestOf,
}

/// The detector's settings.
#[derive(Debug, Clone)]
pub struct CfarParams {
    /// The noise estimate.
    pub kind: CfarKind,
    /// Training cells on each side, along range and along Doppler.
    pub train: (usize, usize),
    /// Guard cells on each side, along range and along Doppler.
    pub guard: (usize, usize),
    /// Power over the noise estimate a cell needs, along range and along Doppler.
    pub threshold: (f32, f32),
    /// Range bins skipped at the near end (the rig's self-return).
    pub skip_near: usize,
    /// Range bins skipped at the far end (the band edge).
    pub skip_far: usize,
    /// Zero-padded azimuth FFT size.
    pub azimuth_fft: usize,
}

impl Default for CfarParams {
    fn default() -> Self {
        // xwr's CASO defaults: training (8, 4), guard (8, 0), SNR (5, 3), bins 10 / 20 dropped.
        CfarParams {
            kind: CfarKind::SmallestOf,
            train: (8, 4),
            guard: (8, 0),
            threshold: (5.0, 3.0),
            skip_near: 10,
            skip_far: 20,
            azimuth_fft: 64,
        }
    }
}

/// A detected point in the sensor frame (x right, y forward, z up), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Right of boresight.
    pub x: f32,
    /// Forward: the z-depth the point has in the camera.
    pub y: f32,
    /// Up.
    pub z: f32,
    /// Radial speed in m/s (positive receding).
    pub speed: f32,
    /// Range–Doppler power of its cell, summed over the virtual array.
    pub power: f32,
}

/// Pinhole grid the depth image is rendered into (the camera's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Focal length along x, in pixels.
    pub fx: f32,
    /// Focal length along y, in pixels.
    pub fy: f32,
    /// Principal point, x.
    pub cx: f32,
    /// Principal point, y.
    pub cy: f32,
}

/// The detector for one radar configuration: its spectrum plan and buffers, reused for
/// every frame.
pub struct CfarDepth {
    processor: Processor,
    spectrum: Vec<Complex32>,
    power: Vec<f32>,
    params: CfarParams,
    radar: FmcwConfig,
    shape: [usize; 4],
}

/// Per-axis CFAR test of cell `i` in `line` (circular when `wrap`).
fn cfar_pass(
    line: &[f32],
    i: usize,
    train: usize,
    guard: usize,
    threshold: f32,
    kind: CfarKind,
    wrap: bool,
) -> bool {
    let n = line.len() as isize;
    let mean = |from: isize, to: isize| -> Option<f32> {
        let mut sum = 0.0;
        let mut count = 0;
        for j in from..to {
            let k = if wrap { j.rem_euclid(n) } else { j };
            if (0..n).contains(&k) {
                sum += line[k as usize];
                count += 1;
            }
        }
        (count > 0).then(|| sum / count as f32)
    };
    let (i, g, t) = (i as isize, guard as isize, train as isize);
    let lead = mean(i - g - t, i - g);
    let lag = mean(i + g + 1, i + g + 1 + t);
    let noise = match (kind, lead, lag) {
        (CfarKind::SmallestOf, Some(a), Some(b)) => a.min(b),
        (CfarKind::CellAveraging, Some(a), Some(b)) => (a + b) / 2.0,
        (_, Some(a), None) | (_, None, Some(a)) => a,
        (_, None, None) => return false,
    };
    line[i as usize] > threshold * noise
}

impl CfarDepth {
    /// A detector for frames of `radar`, with `params`.
    pub fn new(
        radar: FmcwConfig,
        params: CfarParams,
    ) -> Result<CfarDepth, gradeflow_fft::FftError> {
        // Hann on range and Doppler: a strong return's sidelobes (−13 dB unwindowed) would
        // otherwise pass CFAR as a ridge of false detections.
        let windowed = AxisOptions {
            window: true,
            size: None,
        };
        let config = Config {
            range: windowed,
            doppler: windowed,
            ..Config::default()
        };
        let processor = Processor::new(radar.loops, radar.samples, &config)?;
        let shape = processor.output_shape();
        Ok(CfarDepth {
            spectrum: vec![Complex32::new(0.0, 0.0); processor.output_len()],
            power: vec![0.0; shape[0] * shape[3]],
            processor,
            params,
            radar,
            shape,
        })
    }

    /// Detections of one raw frame `[chirps, 3, 4, samples]`.
    pub fn detect(&mut self, frame: &[Complex32]) -> Result<Vec<Point>, gradeflow_fft::FftError> {
        self.processor.spectrum(frame, &mut self.spectrum)?;
        let [nd, ne, na, nr] = self.shape;
        self.power.fill(0.0);
        for d in 0..nd {
            for ea in 0..ne * na {
                let row = &self.spectrum[(d * ne * na + ea) * nr..][..nr];
                for (p, z) in self.power[d * nr..][..nr].iter_mut().zip(row) {
                    *p += z.norm_sqr();
                }
            }
        }
        let p = &self.params;
        let mut points = vec![];
        let mut doppler_line = vec![0.0; nd];
        for r in p.skip_near..nr.saturating_sub(p.skip_far) {
            for (d, v) in doppler_line.iter_mut().enumerate() {
                *v = self.power[d * nr + r];
            }
            for d in 0..nd {
                let range_line = &self.power[d * nr..][..nr];
                if !self.is_peak(d, r)
                    || !cfar_pass(
                        range_line,
                        r,
                        p.train.0,
                        p.guard.0,
                        p.threshold.0,
                        p.kind,
                        false,
                    )
                    || !cfar_pass(
                        &doppler_line,
                        d,
                        p.train.1,
                        p.guard.1,
                        p.threshold.1,
                        p.kind,
                        true,
                    )
                {
                    continue;
                }
                points.push(self.locate(d, r));
            }
        }
        Ok(points)
    }

    /// Peak grouping: a detection must be a local maximum of its 3 × 3 range–Doppler
    /// neighbourhood, so a strong return's main lobe yields one point, not a cluster.
    fn is_peak(&self, d: usize, r: usize) -> bool {
        let [nd, _, _, nr] = self.shape;
        let p = self.power[d * nr + r];
        (-1isize..=1).all(|dd| {
            (-1isize..=1).all(|dr| {
                let dn = (d as isize + dd).rem_euclid(nd as isize) as usize;
                let rn = r as isize + dr;
                (dd == 0 && dr == 0)
                    || rn < 0
                    || rn >= nr as isize
                    || self.power[dn * nr + rn as usize] <= p
            })
        })
    }

    /// Direction of the detection at (Doppler bin d, range bin r).
    fn locate(&self, d: usize, r: usize) -> Point {
        let [nd, ne, na, nr] = self.shape;
        // Undo the shifted 2 × 8 angle FFT: the virtual array values at this cell.
        let mut array = [[Complex32::new(0.0, 0.0); 8]; 2];
        for (row, cells) in array.iter_mut().enumerate() {
            for (col, cell) in cells.iter_mut().enumerate() {
                let mut acc = Complex32::new(0.0, 0.0);
                for e in 0..ne {
                    for a in 0..na {
                        // Shifted bin e ↔ frequency (e − ne/2)/ne.
                        let fe = (e as f32 - (ne / 2) as f32) / ne as f32;
                        let fa = (a as f32 - (na / 2) as f32) / na as f32;
                        let ph = 2.0 * PI * (fe * row as f32 + fa * col as f32);
                        acc += self.spectrum[((d * ne + e) * na + a) * nr + r]
                            * Complex32::from_polar(1.0, ph);
                    }
                }
                *cell = acc / (ne * na) as f32;
            }
        }
        // TDM: TX1 fires in slot 0, TX2 (row 0) in slot 1, TX3 (row 1, columns 4–7) in slot
        // 2; a moving target's phase advances per slot by a third of its per-loop phase.
        let per_loop = 2.0 * PI * (d as f32 - (nd / 2) as f32) / nd as f32;
        let per_slot = per_loop / 3.0;
        for z in &mut array[0][2..6] {
            *z *= Complex32::from_polar(1.0, -per_slot);
        }
        for z in &mut array[1][4..8] {
            *z *= Complex32::from_polar(1.0, -2.0 * per_slot);
        }
        // Azimuth: arg-max of the zero-padded FFT over row 1 (phase π·u per column).
        let n = self.params.azimuth_fft;
        let (mut best, mut best_p) = (0usize, -1.0f32);
        for k in 0..n {
            let f = (k as f32 - (n / 2) as f32) / n as f32;
            let acc: Complex32 = (0..8)
                .map(|c| array[1][c] * Complex32::from_polar(1.0, -2.0 * PI * f * c as f32))
                .sum();
            if acc.norm_sqr() > best_p {
                best_p = acc.norm_sqr();
                best = k;
            }
        }
        let u = (2.0 * (best as f32 - (n / 2) as f32) / n as f32).clamp(-1.0, 1.0);
        // Elevation: row 1 lags row 0 by π·w where they overlap (columns 2–5).
        let cross: Complex32 = (2..6).map(|c| array[1][c] * array[0][c].conj()).sum();
        let w = (cross.arg() / PI).clamp(-1.0, 1.0);
        let range = r as f32 * self.radar.range_resolution() as f32;
        let forward = (1.0 - u * u - w * w).max(0.0).sqrt();
        Point {
            x: range * u,
            y: range * forward,
            z: range * w,
            speed: (d as f32 - (nd / 2) as f32) * self.radar.velocity_resolution() as f32,
            power: best_p,
        }
    }
}

/// Project points into `grid` as z-depth (nearest per pixel), splat each over a square of
/// `splat` pixels' radius, then optionally fill holes from the nearest valid pixel in the row
/// ([`fill_rows`]).
pub fn depth_image(points: &[Point], grid: &Grid, splat: usize, fill: bool, out: &mut [f32]) {
    out.fill(f32::NAN);
    let (w, h) = (grid.width as isize, grid.height as isize);
    for p in points.iter().filter(|p| p.y > 0.05) {
        let u = (grid.cx + grid.fx * p.x / p.y).floor() as isize;
        let v = (grid.cy - grid.fy * p.z / p.y).floor() as isize;
        let s = splat as isize;
        for vv in (v - s).max(0)..=(v + s).min(h - 1) {
            for uu in (u - s).max(0)..=(u + s).min(w - 1) {
                let cell = &mut out[(vv * w + uu) as usize];
                if cell.is_nan() || p.y < *cell {
                    *cell = p.y;
                }
            }
        }
    }
    if fill {
        fill_rows(out, grid.width);
    }
}

/// Fill every NaN pixel of a `width`-wide depth image from the nearest valid pixel in its
/// row (rows without any stay NaN).
pub fn fill_rows(out: &mut [f32], width: usize) {
    for row in out.chunks_mut(width) {
        let valid: Vec<usize> = (0..row.len()).filter(|&i| !row[i].is_nan()).collect();
        if valid.is_empty() {
            continue;
        }
        for i in 0..row.len() {
            if row[i].is_nan() {
                let j = valid[valid.partition_point(|&j| j < i).min(valid.len() - 1)];
                let k = valid[valid.partition_point(|&j| j < i).saturating_sub(1)];
                row[i] = if j.abs_diff(i) < k.abs_diff(i) {
                    row[j]
                } else {
                    row[k]
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cfar_finds_a_peak_above_its_neighbourhood_and_ignores_flat_noise() {
        let mut line = vec![1.0f32; 64];
        line[30] = 20.0;
        for kind in [CfarKind::CellAveraging, CfarKind::SmallestOf] {
            assert!(cfar_pass(&line, 30, 8, 2, 5.0, kind, false));
            assert!(!cfar_pass(&line, 20, 8, 2, 5.0, kind, false));
        }
        // Smallest-of keeps a weak target next to a strong clutter edge.
        let mut edge = vec![1.0f32; 64];
        edge[36..].fill(50.0);
        edge[31] = 8.0;
        assert!(cfar_pass(&edge, 31, 4, 1, 5.0, CfarKind::SmallestOf, false));
        assert!(!cfar_pass(
            &edge,
            31,
            4,
            1,
            5.0,
            CfarKind::CellAveraging,
            false
        ));
    }

    #[test]
    fn points_project_to_nearest_depth_per_pixel() {
        let grid = Grid {
            width: 8,
            height: 4,
            fx: 4.0,
            fy: 4.0,
            cx: 4.0,
            cy: 2.0,
        };
        let pts = [
            Point {
                x: 0.0,
                y: 3.0,
                z: 0.0,
                speed: 0.0,
                power: 1.0,
            },
            Point {
                x: 0.0,
                y: 2.0,
                z: 0.0,
                speed: 0.0,
                power: 1.0,
            },
        ];
        let mut out = vec![0.0; 32];
        depth_image(&pts, &grid, 0, false, &mut out);
        assert_eq!(out[2 * 8 + 4], 2.0);
        assert_eq!(out.iter().filter(|d| !d.is_nan()).count(), 1);
        depth_image(&pts, &grid, 0, true, &mut out);
        assert!(out[2 * 8..3 * 8].iter().all(|d| *d == 2.0));
        assert!(out[0].is_nan(), "rows without returns stay invalid");
    }
}
