//! Reading recorded radar sessions.
//!
//! - **red-rover / I/Q-1M** radar directories: `iq` (raw little-endian int16 frames),
//!   `ts` (float64 epoch seconds per frame), `valid` (uint8, 0 = frame had zero-filled
//!   drops) and `meta.json` describing each channel's format, dtype and shape.
//! - **DCA1000 `.bin`** captures as mmWave Studio or xwr write them: int16 IIQQ frames back
//!   to back, no timestamps (the caller gives a frame period).
//!
//! Bad input is an error naming the file and what is wrong, never a panic.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// A recording's file that cannot be read, or is not what the format says.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file cannot be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why it cannot be read.
        source: std::io::Error,
    },
    /// The file is malformed or disagrees with the others.
    #[error("{}: {message}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

fn invalid(path: &Path, message: impl Into<String>) -> RecordingError {
    RecordingError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RecordingError + '_ {
    move |source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A recorded session of raw frames, read one frame at a time.
pub struct Recording {
    iq_path: PathBuf,
    iq: File,
    /// int16 values per frame.
    frame_len: usize,
    /// The int16 shape of one frame, `[chirps, tx, rx, 2·samples]`.
    pub frame_shape: Vec<usize>,
    /// Frames in the recording.
    pub frames: usize,
    /// Acquisition time of each frame in seconds since the UNIX epoch (when recorded).
    pub timestamps: Option<Vec<f64>>,
    /// Per-frame validity; false = the capture zero-filled lost packets.
    pub valid: Option<Vec<bool>>,
}

/// One channel's entry in a red-rover `meta.json`.
#[derive(serde::Deserialize)]
struct Channel {
    format: String,
    #[serde(rename = "type")]
    dtype: String,
    shape: Vec<usize>,
}

impl Recording {
    /// Open a red-rover radar directory (the one holding `iq`, `ts`, `valid`, `meta.json`).
    pub fn open_rover(dir: &Path) -> Result<Recording, RecordingError> {
        let meta_path = dir.join("meta.json");
        let text = std::fs::read_to_string(&meta_path).map_err(io(&meta_path))?;
        let meta: std::collections::BTreeMap<String, Channel> = serde_json::from_str(&text)
            .map_err(|e| invalid(&meta_path, format!("not a red-rover channel table: {e}")))?;
        let iq = meta
            .get("iq")
            .ok_or_else(|| invalid(&meta_path, "no `iq` channel"))?;
        if iq.format != "raw" {
            return Err(invalid(
                &meta_path,
                format!("iq format {:?} is not supported (only raw)", iq.format),
            ));
        }
        if iq.dtype != "i2" && iq.dtype != "<i2" {
            return Err(invalid(
                &meta_path,
                format!("iq type {:?}, expected i2 (int16)", iq.dtype),
            ));
        }
        if iq.shape.len() != 4 || iq.shape[3] % 2 != 0 {
            return Err(invalid(
                &meta_path,
                format!(
                    "iq shape {:?}, expected [chirps, tx, rx, 2·samples]",
                    iq.shape
                ),
            ));
        }
        let mut rec = Recording::open_raw(&dir.join("iq"), iq.shape.clone())?;
        let ts_path = dir.join("ts");
        if !ts_path.exists() {
            return Err(invalid(
                &ts_path,
                "missing: a red-rover radar channel needs timestamps",
            ));
        }
        let ts = read_timestamps(&ts_path)?;
        if ts.len() < rec.frames {
            return Err(invalid(
                &ts_path,
                format!("{} timestamps for {} frames", ts.len(), rec.frames),
            ));
        }
        rec.timestamps = Some(ts[..rec.frames].to_vec());
        let valid_path = dir.join("valid");
        if valid_path.exists() {
            let v = read_all(&valid_path)?;
            if v.len() < rec.frames {
                return Err(invalid(
                    &valid_path,
                    format!("{} flags for {} frames", v.len(), rec.frames),
                ));
            }
            rec.valid = Some(v[..rec.frames].iter().map(|b| *b != 0).collect());
        }
        Ok(rec)
    }

    /// Open a file of back-to-back int16 frames of `frame_shape` (a DCA1000 `.bin`).
    pub fn open_raw(path: &Path, frame_shape: Vec<usize>) -> Result<Recording, RecordingError> {
        let iq = File::open(path).map_err(io(path))?;
        let bytes = iq.metadata().map_err(io(path))?.len();
        let frame_len: usize = frame_shape.iter().product();
        let frame_bytes = (frame_len * 2) as u64;
        if frame_bytes == 0 {
            return Err(invalid(path, "frame shape is empty"));
        }
        if bytes % frame_bytes != 0 {
            return Err(invalid(
                path,
                format!(
                    "{bytes} bytes is not a whole number of {frame_bytes}-byte frames of shape {frame_shape:?} \
                     (truncated, or recorded with another configuration)"
                ),
            ));
        }
        if bytes == 0 {
            return Err(invalid(path, "the recording holds no frames"));
        }
        Ok(Recording {
            iq_path: path.to_path_buf(),
            iq,
            frame_len,
            frame_shape,
            frames: (bytes / frame_bytes) as usize,
            timestamps: None,
            valid: None,
        })
    }

    /// Read frame `i` as int16 IIQQ values.
    pub fn read_frame(&mut self, i: usize, out: &mut [i16]) -> Result<(), RecordingError> {
        if i >= self.frames || out.len() != self.frame_len {
            return Err(invalid(
                &self.iq_path,
                format!(
                    "frame {i} of {} into a buffer of {}",
                    self.frames,
                    out.len()
                ),
            ));
        }
        let mut bytes = vec![0u8; self.frame_len * 2];
        self.iq
            .seek(SeekFrom::Start((i * self.frame_len * 2) as u64))
            .and_then(|_| self.iq.read_exact(&mut bytes))
            .map_err(io(&self.iq_path))?;
        for (o, b) in out.iter_mut().zip(bytes.chunks_exact(2)) {
            *o = i16::from_le_bytes([b[0], b[1]]);
        }
        Ok(())
    }
}

/// A red-rover timestamp channel: float64 little-endian epoch seconds, non-decreasing.
pub fn read_timestamps(path: &Path) -> Result<Vec<f64>, RecordingError> {
    let bytes = read_all(path)?;
    if bytes.len() % 8 != 0 {
        return Err(invalid(
            path,
            format!(
                "{} bytes is not a whole number of float64 timestamps",
                bytes.len()
            ),
        ));
    }
    let ts: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
        .collect();
    if let Some(i) = ts
        .windows(2)
        .position(|w| w[1].partial_cmp(&w[0]).is_none_or(|o| o.is_lt()) || !w[0].is_finite())
    {
        return Err(invalid(
            path,
            format!("timestamps are not increasing at entry {}", i + 1),
        ));
    }
    Ok(ts)
}

fn read_all(path: &Path) -> Result<Vec<u8>, RecordingError> {
    std::fs::read(path).map_err(io(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHAPE: [usize; 4] = [2, 3, 4, 8];

    fn write_rover(dir: &Path, frames: usize, ts: Option<&[f64]>, meta: &str) {
        let n: usize = SHAPE.iter().product::<usize>() * frames;
        let iq: Vec<u8> = (0..n as i16).flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(dir.join("iq"), iq).unwrap();
        if let Some(ts) = ts {
            std::fs::write(
                dir.join("ts"),
                ts.iter().flat_map(|t| t.to_le_bytes()).collect::<Vec<u8>>(),
            )
            .unwrap();
        }
        std::fs::write(dir.join("valid"), vec![1u8; frames]).unwrap();
        std::fs::write(dir.join("meta.json"), meta).unwrap();
    }

    const META: &str = r#"{"iq": {"format": "raw", "type": "i2", "shape": [2, 3, 4, 8]},
        "ts": {"format": "raw", "type": "f8", "shape": []}, "valid": {"format": "raw", "type": "u1", "shape": []}}"#;

    #[test]
    fn reads_a_rover_session() {
        let d = tempfile::tempdir().unwrap();
        write_rover(d.path(), 3, Some(&[1.0, 1.05, 1.1]), META);
        let mut r = Recording::open_rover(d.path()).unwrap();
        assert_eq!(r.frames, 3);
        let mut buf = vec![0i16; 192];
        r.read_frame(1, &mut buf).unwrap();
        assert_eq!(buf[0], 192);
        assert_eq!(r.timestamps.as_deref(), Some(&[1.0, 1.05, 1.1][..]));
    }

    fn error(dir: &Path) -> String {
        match Recording::open_rover(dir) {
            Ok(_) => panic!("accepted a bad recording"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn malformed_sessions_are_refused_with_the_file_and_the_reason() {
        let d = tempfile::tempdir().unwrap();
        write_rover(d.path(), 3, None, META);
        assert!(
            error(d.path()).contains("ts: missing"),
            "{}",
            error(d.path())
        );

        write_rover(d.path(), 3, Some(&[1.0, 2.0]), META);
        assert!(error(d.path()).contains("2 timestamps for 3 frames"));

        write_rover(d.path(), 3, Some(&[1.0, 0.5, 2.0]), META);
        assert!(error(d.path()).contains("not increasing"));

        write_rover(
            d.path(),
            3,
            Some(&[1.0, 1.1, 1.2]),
            &META.replace("raw\", \"type\": \"i2", "lzmaf\", \"type\": \"i2"),
        );
        assert!(error(d.path()).contains("not supported"));

        write_rover(d.path(), 3, Some(&[1.0, 1.1, 1.2]), "{\"iq\": ");
        assert!(error(d.path()).contains("meta.json: not a red-rover channel table"));

        write_rover(d.path(), 3, Some(&[1.0, 1.1, 1.2]), META);
        let iq = std::fs::read(d.path().join("iq")).unwrap();
        std::fs::write(d.path().join("iq"), &iq[..iq.len() - 10]).unwrap();
        assert!(error(d.path()).contains("truncated"), "{}", error(d.path()));

        std::fs::remove_file(d.path().join("meta.json")).unwrap();
        assert!(error(d.path()).contains("meta.json"));
    }
}
