//! Replaying recorded image sequences, matched to radar frames.
//!
//! A sequence is a directory of PNG or JPEG files in name order, with their capture times in
//! a `ts` file (float64 epoch seconds, one per image, as red-rover writes them). Each radar
//! frame takes the nearest image within the tolerance (the paper's 50 ms); a radar frame
//! without one gets no image, and is counted.

pub use gradeflow_radar::recording::read_timestamps;
use std::path::{Path, PathBuf};

/// Errors name the file; timestamp files are read as the radar's recordings are.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A file or directory cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why it cannot be read.
        source: std::io::Error,
    },
    /// A file is not what a sequence needs.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The `ts` file is not a valid timestamp file.
    #[error(transparent)]
    Timestamps(#[from] gradeflow_radar::recording::RecordingError),
}

fn invalid(path: &Path, message: impl Into<String>) -> ReplayError {
    ReplayError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// An image sequence: its images in name order and their capture times.
pub struct ImageSequence {
    dir: PathBuf,
    files: Vec<PathBuf>,
    /// Capture time of each image, seconds (any epoch, the radar's `ts` one).
    pub timestamps: Vec<f64>,
}

impl ImageSequence {
    /// Open the sequence in `dir`: its `.png`/`.jpg` files and a `ts` file with one
    /// timestamp per image.
    pub fn open(dir: &Path) -> Result<ImageSequence, ReplayError> {
        let rd = std::fs::read_dir(dir).map_err(|source| ReplayError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|e| {
                    matches!(
                        e.to_ascii_lowercase().to_str(),
                        Some("png" | "jpg" | "jpeg")
                    )
                })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(invalid(dir, "no .png or .jpg images"));
        }
        let ts_path = dir.join("ts");
        if !ts_path.exists() {
            return Err(invalid(
                &ts_path,
                "missing: an image sequence needs one timestamp per image",
            ));
        }
        let timestamps = read_timestamps(&ts_path)?;
        if timestamps.len() != files.len() {
            return Err(invalid(
                &ts_path,
                format!("{} timestamps for {} images", timestamps.len(), files.len()),
            ));
        }
        Ok(ImageSequence {
            dir: dir.to_path_buf(),
            files,
            timestamps,
        })
    }

    /// How many images it holds.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether it holds no image (never, once opened).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// The image nearest to `t` (seconds) if it is within `tolerance`.
    pub fn nearest(&self, t: f64, tolerance: f64) -> Option<usize> {
        let i = self.timestamps.partition_point(|&x| x < t);
        [i.checked_sub(1), (i < self.timestamps.len()).then_some(i)]
            .into_iter()
            .flatten()
            .min_by(|&a, &b| {
                (self.timestamps[a] - t)
                    .abs()
                    .total_cmp(&(self.timestamps[b] - t).abs())
            })
            .filter(|&j| (self.timestamps[j] - t).abs() <= tolerance)
    }

    /// Decode image `i` as RGB8 of exactly `width` × `height`, resizing if needed.
    pub fn load(&self, i: usize, width: u32, height: u32) -> Result<Vec<u8>, ReplayError> {
        let path = &self.files[i];
        let img = image::open(path)
            .map_err(|e| invalid(path, format!("cannot decode: {e}")))?
            .to_rgb8();
        let img = if img.dimensions() == (width, height) {
            img
        } else {
            image::imageops::resize(&img, width, height, image::imageops::FilterType::Triangle)
        };
        Ok(img.into_raw())
    }

    /// The sequence's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_seq(dir: &Path, times: &[f64]) {
        for (i, _) in times.iter().enumerate() {
            let img = image::RgbImage::from_pixel(32, 16, image::Rgb([i as u8 * 40, 0, 0]));
            img.save(dir.join(format!("{i:06}.png"))).unwrap();
        }
        std::fs::write(
            dir.join("ts"),
            times
                .iter()
                .flat_map(|t| t.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap();
    }

    #[test]
    fn radar_frames_take_the_nearest_image_within_50_ms() {
        let d = tempfile::tempdir().unwrap();
        write_seq(d.path(), &[10.00, 10.033, 10.066, 10.30]);
        let s = ImageSequence::open(d.path()).unwrap();
        assert_eq!(s.nearest(10.04, 0.05), Some(1));
        assert_eq!(s.nearest(10.05, 0.05), Some(2));
        assert_eq!(
            s.nearest(10.20, 0.05),
            None,
            "no image within 50 ms: dropped"
        );
        assert_eq!(s.nearest(9.96, 0.05), Some(0));
        let px = s.load(2, 64, 32).unwrap();
        assert_eq!(px.len(), 64 * 32 * 3);
        assert_eq!(px[0], 80, "decoded and resized");
    }

    #[test]
    fn malformed_sequences_are_refused_with_the_file() {
        let d = tempfile::tempdir().unwrap();
        assert!(
            ImageSequence::open(d.path())
                .err()
                .unwrap()
                .to_string()
                .contains("no .png or .jpg")
        );
        write_seq(d.path(), &[1.0, 2.0]);
        std::fs::write(d.path().join("ts"), 1.0f64.to_le_bytes()).unwrap();
        assert!(
            ImageSequence::open(d.path())
                .err()
                .unwrap()
                .to_string()
                .contains("1 timestamps for 2 images")
        );
        std::fs::write(
            d.path().join("ts"),
            [2.0f64, 1.0]
                .iter()
                .flat_map(|t| t.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap();
        assert!(
            ImageSequence::open(d.path())
                .err()
                .unwrap()
                .to_string()
                .contains("not increasing")
        );
        std::fs::write(
            d.path().join("ts"),
            [1.0f64, 2.0]
                .iter()
                .flat_map(|t| t.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .unwrap();
        std::fs::write(d.path().join("000001.png"), b"not a png").unwrap();
        let s = ImageSequence::open(d.path()).unwrap();
        assert!(
            s.load(1, 32, 16)
                .err()
                .unwrap()
                .to_string()
                .contains("cannot decode")
        );
    }
}
