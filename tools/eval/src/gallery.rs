//! The qualitative gallery: per condition, a few frames as rows of RGB | smoky RGB | ground
//! truth | CFAR | radar_depth | decoded_radar | GRADE | |error|, the way the paper's figures
//! show them. Which frames ([`choose`]) is decided before the run from the split alone, so
//! the metrics node can keep just those frames' depth maps; [`render`] draws them.

use crate::{Condition, EvalError};
use plotters::prelude::*;
use std::path::Path;

/// The depth panels of a row, by the metrics node's input names, after the two images.
pub const DEPTH_PANELS: [&str; 5] = ["depth", "cfar", "radar_depth", "decoded_radar", "grade"];

/// The method whose error the last panel shows.
pub const ERROR_OF: &str = "grade";

/// Column titles, in panel order.
const TITLES: [&str; 8] = [
    "RGB (clear)",
    "RGB (smoky)",
    "ground truth",
    "CFAR",
    "radar_depth",
    "decoded_radar",
    "GRADE",
    "|GRADE − truth|",
];

/// Header and row-label heights (pixels).
const HEADER: u32 = 28;

/// Up to `per` frames of each condition, spread over buildings: the middle frame of each
/// building's run of that condition, buildings in turn, then further frames evenly spaced
/// through the condition's frames when there are fewer buildings than `per`. Frames are
/// split indices, in split order within a condition.
pub fn choose(
    conditions: &[Condition],
    buildings: &[u64],
    per: usize,
) -> Vec<(Condition, Vec<usize>)> {
    Condition::ALL
        .into_iter()
        .filter_map(|c| {
            let frames: Vec<usize> = (0..conditions.len())
                .filter(|&i| conditions[i] == c)
                .collect();
            if frames.is_empty() {
                return None;
            }
            let mut ids: Vec<u64> = Vec::new();
            for &i in &frames {
                if !ids.contains(&buildings[i]) {
                    ids.push(buildings[i]);
                }
            }
            let mut chosen: Vec<usize> = Vec::new();
            for b in ids.iter().take(per) {
                let of: Vec<usize> = frames
                    .iter()
                    .copied()
                    .filter(|&i| buildings[i] == *b)
                    .collect();
                chosen.push(of[of.len() / 2]);
            }
            let mut k = 0;
            while chosen.len() < per.min(frames.len()) {
                let i = frames[(k * frames.len()) / per.max(1) % frames.len()];
                if !chosen.contains(&i) {
                    chosen.push(i);
                }
                k += 1;
            }
            chosen.sort_unstable();
            Some((c, chosen))
        })
        .collect()
}

/// One row's inputs: the two images (interleaved RGB) and each of [`DEPTH_PANELS`]'
/// depth maps (metres, NaN = none), `None` where the graph has no such method.
pub struct Row {
    /// What the row shows, e.g. "frame 412, building 1006".
    pub label: String,
    /// The smoke-free image.
    pub clear: Vec<u8>,
    /// The smoky image.
    pub smoky: Vec<u8>,
    /// Ground truth and predictions, in [`DEPTH_PANELS`] order.
    pub depths: Vec<Option<Vec<f32>>>,
}

/// A linear colour scale from `lo` to `hi` on `gradient`; NaN (no depth) is black.
fn colour(gradient: colorous::Gradient, lo: f32, hi: f32, v: f32) -> [u8; 3] {
    if !v.is_finite() {
        return [0, 0, 0];
    }
    let t = ((v - lo) / (hi - lo).max(1e-6)).clamp(0.0, 1.0);
    let c = gradient.eval_continuous(t as f64);
    [c.r, c.g, c.b]
}

/// Draw `rows` of `w` × `h` panels into `path` (PNG): a labelled header, one row per
/// frame. Depths share one scale per row, the ground truth's range; the error panel has its
/// own, 0 to the row's 99th percentile, written on the row.
pub fn render(rows: &[Row], [h, w]: [usize; 2], path: &Path) -> Result<(), EvalError> {
    let fail = |message: String| EvalError::Gallery {
        path: path.to_path_buf(),
        message,
    };
    let (pw, ph) = (w as u32, h as u32);
    let (width, height) = (
        pw * TITLES.len() as u32,
        HEADER + rows.len() as u32 * (ph + HEADER),
    );
    let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([255, 255, 255]));
    let mut put = |panel: u32, row: usize, pixels: &mut dyn Iterator<Item = [u8; 3]>| {
        let y0 = HEADER + row as u32 * (ph + HEADER) + HEADER;
        for (i, p) in pixels.enumerate() {
            let (x, y) = (i as u32 % pw, i as u32 / pw);
            img.put_pixel(panel * pw + x, y0 + y, image::Rgb(p));
        }
    };
    let mut notes = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        for (panel, rgb) in [&row.clear, &row.smoky].into_iter().enumerate() {
            put(
                panel as u32,
                r,
                &mut rgb.chunks(3).map(|c| [c[0], c[1], c[2]]),
            );
        }
        let truth = row.depths[0]
            .as_deref()
            .ok_or_else(|| fail("no ground truth".into()))?;
        let finite: Vec<f32> = truth.iter().copied().filter(|v| v.is_finite()).collect();
        let lo = finite.iter().copied().fold(f32::INFINITY, f32::min);
        let hi = finite.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 1.0) };
        for (k, depth) in row.depths.iter().enumerate() {
            let panel = 2 + k as u32;
            match depth {
                Some(d) => put(
                    panel,
                    r,
                    &mut d.iter().map(|&v| colour(colorous::VIRIDIS, lo, hi, v)),
                ),
                None => put(panel, r, &mut std::iter::repeat_n([128, 128, 128], w * h)),
            }
        }
        let error_of = DEPTH_PANELS
            .iter()
            .position(|&p| p == ERROR_OF)
            .expect("listed");
        let error: Vec<f32> = match &row.depths[error_of] {
            Some(d) => d.iter().zip(truth).map(|(p, t)| (p - t).abs()).collect(),
            None => vec![f32::NAN; w * h],
        };
        let mut sorted: Vec<f32> = error.iter().copied().filter(|v| v.is_finite()).collect();
        sorted.sort_by(f32::total_cmp);
        let top = sorted
            .get(sorted.len() * 99 / 100)
            .copied()
            .unwrap_or(1.0)
            .max(0.01);
        put(
            7,
            r,
            &mut error
                .iter()
                .map(|&v| colour(colorous::INFERNO, 0.0, top, v)),
        );
        notes.push(format!(
            "{}   depth {lo:.2}–{hi:.2} m (viridis, black: no depth)   |error| 0–{top:.2} m (inferno)",
            row.label
        ));
    }
    // Text through plotters, on the same pixels, with the tables' embedded font.
    crate::plot::register_font()?;
    {
        let buf: &mut [u8] = &mut img;
        let root = BitMapBackend::with_buffer(buf, (width, height)).into_drawing_area();
        let font = ("sans-serif", 15).into_font();
        let draw = |s: &str, x: u32, y: u32| {
            root.draw(&Text::new(
                s.to_string(),
                (x as i32 + 4, y as i32 + 6),
                font.clone(),
            ))
            .map_err(|e| fail(e.to_string()))
        };
        for (i, t) in TITLES.iter().enumerate() {
            draw(t, i as u32 * pw, 0)?;
        }
        for (r, note) in notes.iter().enumerate() {
            draw(note, 0, HEADER + r as u32 * (ph + HEADER))?;
        }
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    img.save(path).map_err(|e| fail(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use Condition::*;

    #[test]
    fn frames_spread_over_buildings_then_through_the_condition() {
        // Building 1: clear 0–3, heavy 4–5; building 2: clear 6–9; building 3: heavy 10.
        let c = [
            Clear, Clear, Clear, Clear, Heavy, Heavy, Clear, Clear, Clear, Clear, Heavy,
        ];
        let b = [1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 3];
        let chosen = choose(&c, &b, 3);
        assert_eq!(chosen.len(), 2, "no light or medium frames");
        let (clear, heavy) = (&chosen[0], &chosen[1]);
        assert_eq!(clear.0, Clear);
        // The middle of each building's clear run (2 and 8), then one more spread frame.
        assert!(
            clear.1.contains(&2) && clear.1.contains(&8) && clear.1.len() == 3,
            "{clear:?}"
        );
        assert_eq!(heavy, &(Heavy, vec![4, 5, 10]));
        assert_eq!(choose(&c, &b, 3), chosen, "deterministic");
    }

    #[test]
    fn a_gallery_png_has_a_header_and_one_row_per_frame() {
        let (h, w) = (8, 12);
        let depth: Vec<f32> = (0..h * w).map(|i| 1.0 + (i % w) as f32).collect();
        let row = Row {
            label: "frame 0".into(),
            clear: vec![200; h * w * 3],
            smoky: vec![90; h * w * 3],
            depths: vec![
                Some(depth.clone()),
                None,
                Some(depth.clone()),
                None,
                Some(depth),
            ],
        };
        let dir = std::env::temp_dir().join(format!("gradeflow-gallery-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("clear.png");
        render(&[row], [h, w], &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(img.dimensions(), (8 * w as u32, HEADER + HEADER + h as u32));
        let y = 2 * HEADER + 2;
        // The clear image, a missing method in grey, GRADE's zero error at the map's start.
        assert_eq!(img.get_pixel(1, y).0, [200, 200, 200]);
        assert_eq!(img.get_pixel(3 * w as u32 + 1, y).0, [128, 128, 128]);
        let c = colorous::INFERNO.eval_continuous(0.0);
        assert_eq!(img.get_pixel(7 * w as u32 + 1, y).0, [c.r, c.g, c.b]);
    }
}
