//! Reading one frame-major array: frame i is one contiguous read at a known offset, so a
//! multi-gigabyte `radar.npy` is never loaded whole.

use crate::DatasetError;
use npyz::NpyHeader;
use std::fs::File;
use std::io::{BufReader, Seek};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// One frame-major array.
pub struct FrameArray {
    path: PathBuf,
    file: File,
    data_offset: u64,
    frames: u64,
    frame_shape: Vec<u64>,
    frame_bytes: u64,
    descr: String,
}

impl FrameArray {
    /// Open a `.npy` file and check that its data is all there.
    pub fn open(path: &Path) -> Result<FrameArray, DatasetError> {
        let fail = |message: String| DatasetError {
            path: path.to_path_buf(),
            message,
        };
        let file = File::open(path).map_err(|e| fail(e.to_string()))?;
        let mut reader = BufReader::new(&file);
        let header = NpyHeader::from_reader(&mut reader)
            .map_err(|e| fail(format!("not a .npy file: {e}")))?;
        let data_offset = reader.stream_position().map_err(|e| fail(e.to_string()))?;
        if header.order() != npyz::Order::C {
            return Err(fail("Fortran-ordered arrays are not supported".into()));
        }
        let shape = header.shape().to_vec();
        let Some((&frames, frame_shape)) = shape.split_first() else {
            return Err(fail("a scalar, not a frame-major array".into()));
        };
        // `descr` is the Python literal (`'<f4'`).
        let descr = header.dtype().descr().trim_matches('\'').to_string();
        let item = match descr.as_str() {
            "|u1" | "<u1" | "|i1" => 1,
            "<i2" | "<u2" => 2,
            "<f4" | "<i4" | "<u4" => 4,
            "<f8" | "<u8" | "<i8" => 8,
            other => return Err(fail(format!("unsupported dtype {other}"))),
        };
        let frame_bytes = frame_shape.iter().product::<u64>() * item;
        let len = file.metadata().map_err(|e| fail(e.to_string()))?.len();
        if len < data_offset + frames * frame_bytes {
            return Err(fail(format!(
                "truncated: {frames} frames of {frame_bytes} bytes need {} bytes after the header, the file has {}",
                frames * frame_bytes,
                len.saturating_sub(data_offset)
            )));
        }
        Ok(FrameArray {
            path: path.to_path_buf(),
            file,
            data_offset,
            frames,
            frame_shape: frame_shape.to_vec(),
            frame_bytes,
            descr,
        })
    }

    /// Frames in the array (its leading axis).
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Shape of one frame (the array's shape without the leading frame axis).
    pub fn frame_shape(&self) -> &[u64] {
        &self.frame_shape
    }

    /// numpy's type string, e.g. `<f4`.
    pub fn descr(&self) -> &str {
        &self.descr
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.frame_bytes as usize
    }

    /// Read frame `i`'s bytes (little-endian, as numpy wrote them) into `dst`.
    pub fn read(&self, i: u64, dst: &mut [u8]) -> Result<(), DatasetError> {
        let fail = |message: String| DatasetError {
            path: self.path.clone(),
            message,
        };
        if i >= self.frames || dst.len() as u64 != self.frame_bytes {
            return Err(fail(format!(
                "frame {i} of {} into {} bytes (a frame is {})",
                self.frames,
                dst.len(),
                self.frame_bytes
            )));
        }
        self.file
            .read_exact_at(dst, self.data_offset + i * self.frame_bytes)
            .map_err(|e| fail(format!("frame {i}: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npyz::WriterBuilder;

    #[test]
    fn frames_read_at_their_offsets_and_truncation_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.npy");
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&[3, 2, 2])
            .writer(std::io::BufWriter::new(File::create(&path).unwrap()))
            .begin_nd()
            .unwrap();
        for v in 0..12 {
            w.push(&(v as f32)).unwrap();
        }
        w.finish().unwrap();
        let a = FrameArray::open(&path).unwrap();
        assert_eq!(
            (a.frames(), a.frame_shape(), a.descr()),
            (3, &[2, 2][..], "<f4")
        );
        let mut buf = vec![0u8; 16];
        a.read(2, &mut buf).unwrap();
        let got: Vec<f32> = buf
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(got, [8.0, 9.0, 10.0, 11.0]);
        assert!(a.read(3, &mut buf).is_err());

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
        let err = FrameArray::open(&path).err().unwrap().to_string();
        assert!(err.contains("a.npy") && err.contains("truncated"), "{err}");
    }
}
