//! Writing a split frame by frame, each array streamed to its `.npy` file, so a split larger
//! than memory is never held whole.

use crate::DatasetError;
use crate::format::{Array, META_FILE, Meta, RadarKind};
use npyz::WriterBuilder;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// One frame of every array.
pub struct Frame<'a> {
    /// The radar frame.
    pub radar: Radar<'a>,
    /// `[H, W, 3]`, with smoke.
    pub rgb: &'a [u8],
    /// `[H, W, 3]`, the same view without smoke.
    pub clear: &'a [u8],
    /// `[H, W]`.
    pub depth: &'a [f32],
    /// IR reading, extinction β (1/m), mean transmission.
    pub smoke: [f32; 3],
    /// fx, fy, cx, cy.
    pub intrinsics: [f32; 4],
    /// The building's seed.
    pub building: u64,
    /// The scene frame id.
    pub frame: u64,
}

/// A radar frame of the split's [`RadarKind`].
pub enum Radar<'a> {
    /// IIQQ words.
    Raw(&'a [i16]),
    /// Magnitude and phase.
    Spectrum(&'a [f32]),
}

/// One array being written.
struct Npy<T: npyz::Serialize + npyz::AutoSerialize> {
    path: PathBuf,
    /// Elements per frame.
    per_frame: usize,
    writer: npyz::NpyWriter<T, BufWriter<File>>,
}

impl<T: npyz::Serialize + npyz::AutoSerialize> Npy<T> {
    fn create(
        dir: &Path,
        array: Array,
        frames: u64,
        frame_shape: &[u64],
    ) -> Result<Self, DatasetError> {
        let path = dir.join(array.file());
        let fail = |e: std::io::Error| DatasetError {
            path: path.clone(),
            message: format!("cannot create: {e}"),
        };
        let file = File::create(&path).map_err(fail)?;
        let shape: Vec<u64> = [&[frames][..], frame_shape].concat();
        let writer = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&shape)
            .writer(BufWriter::new(file))
            .begin_nd()
            .map_err(fail)?;
        Ok(Npy {
            per_frame: frame_shape.iter().product::<u64>() as usize,
            path,
            writer,
        })
    }

    fn push(&mut self, values: &[T]) -> Result<(), DatasetError> {
        if values.len() != self.per_frame {
            return Err(DatasetError {
                path: self.path.clone(),
                message: format!(
                    "a frame of {} values, the array's frames have {}",
                    values.len(),
                    self.per_frame
                ),
            });
        }
        for v in values {
            self.writer.push(v).map_err(|e| self.error(e))?;
        }
        Ok(())
    }

    fn finish(self) -> Result<(), DatasetError> {
        let path = self.path;
        self.writer.finish().map_err(|e| DatasetError {
            message: e.to_string(),
            path,
        })
    }

    fn error(&self, e: std::io::Error) -> DatasetError {
        DatasetError {
            path: self.path.clone(),
            message: e.to_string(),
        }
    }
}

enum RadarNpy {
    Raw(Npy<i16>),
    Spectrum(Npy<f32>),
}

/// A split being written; [`finish`](Self::finish) completes the arrays and writes
/// `meta.json`.
pub struct SplitWriter {
    dir: PathBuf,
    meta: Meta,
    pushed: u64,
    radar: RadarNpy,
    rgb: Npy<u8>,
    clear: Npy<u8>,
    depth: Npy<f32>,
    smoke: Npy<f32>,
    intrinsics: Npy<f32>,
    building: Npy<u64>,
    frame: Npy<u64>,
}

impl SplitWriter {
    /// Create the arrays of a split of `meta.frames` frames in `dir` (which must exist), with
    /// radar frames of `radar_shape` and images of the size `meta.camera` gives.
    pub fn create(
        dir: &Path,
        meta: Meta,
        radar_shape: &[u64],
    ) -> Result<SplitWriter, DatasetError> {
        let n = meta.frames;
        let (h, w) = (meta.camera.height as u64, meta.camera.width as u64);
        let kind = meta.radar.kind;
        let radar = match kind {
            RadarKind::Raw => RadarNpy::Raw(Npy::create(dir, Array::Radar(kind), n, radar_shape)?),
            RadarKind::Spectrum => {
                RadarNpy::Spectrum(Npy::create(dir, Array::Radar(kind), n, radar_shape)?)
            }
        };
        Ok(SplitWriter {
            dir: dir.to_path_buf(),
            radar,
            rgb: Npy::create(dir, Array::Rgb, n, &[h, w, 3])?,
            clear: Npy::create(dir, Array::Clear, n, &[h, w, 3])?,
            depth: Npy::create(dir, Array::Depth, n, &[h, w])?,
            smoke: Npy::create(dir, Array::Smoke, n, &[3])?,
            intrinsics: Npy::create(dir, Array::Intrinsics, n, &[4])?,
            building: Npy::create(dir, Array::Building, n, &[])?,
            frame: Npy::create(dir, Array::Frame, n, &[])?,
            meta,
            pushed: 0,
        })
    }

    /// Append one frame to every array.
    pub fn push(&mut self, f: &Frame) -> Result<(), DatasetError> {
        if self.pushed == self.meta.frames {
            return Err(self.meta_error(format!(
                "the split has {} frames, a frame more was written",
                self.meta.frames
            )));
        }
        match (&mut self.radar, &f.radar) {
            (RadarNpy::Raw(out), Radar::Raw(x)) => out.push(x)?,
            (RadarNpy::Spectrum(out), Radar::Spectrum(x)) => out.push(x)?,
            _ => {
                return Err(self.meta_error(format!(
                    "a radar frame of the other kind in a split of {:?} radar",
                    self.meta.radar.kind
                )));
            }
        }
        self.rgb.push(f.rgb)?;
        self.clear.push(f.clear)?;
        self.depth.push(f.depth)?;
        self.smoke.push(&f.smoke)?;
        self.intrinsics.push(&f.intrinsics)?;
        self.building.push(&[f.building])?;
        self.frame.push(&[f.frame])?;
        self.pushed += 1;
        Ok(())
    }

    /// Complete the arrays (every frame must have been pushed) and write `meta.json`.
    pub fn finish(self) -> Result<(), DatasetError> {
        if self.pushed != self.meta.frames {
            return Err(self.meta_error(format!(
                "{} of the split's {} frames were written",
                self.pushed, self.meta.frames
            )));
        }
        match self.radar {
            RadarNpy::Raw(a) => a.finish()?,
            RadarNpy::Spectrum(a) => a.finish()?,
        }
        self.rgb.finish()?;
        self.clear.finish()?;
        self.depth.finish()?;
        self.smoke.finish()?;
        self.intrinsics.finish()?;
        self.building.finish()?;
        self.frame.finish()?;
        let path = self.dir.join(META_FILE);
        let json = self.meta.to_json().map_err(|e| DatasetError {
            path: path.clone(),
            message: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|e| DatasetError {
            path,
            message: e.to_string(),
        })
    }

    fn meta_error(&self, message: String) -> DatasetError {
        DatasetError {
            path: self.dir.clone(),
            message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FrameArray;
    use crate::format::{CameraMeta, RadarMeta, SmokeMeta};

    fn meta(frames: u64, kind: RadarKind) -> Meta {
        Meta {
            format: crate::format::FORMAT.into(),
            frames,
            buildings: vec![7],
            frame_stride: 5,
            scene_fps: 10.0,
            radar: RadarMeta::new(kind, "tiny", 0.1, 11.18, 0.05),
            camera: CameraMeta::new(3, 2, [2.0, 2.0, 1.5, 1.0]),
            smoke: SmokeMeta::new(0.32),
        }
    }

    /// Frame i's values, distinct per frame and array.
    fn frame_values(i: u64) -> (Vec<i16>, Vec<u8>, Vec<u8>, Vec<f32>) {
        let radar = (0..4).map(|j| (i * 10 + j) as i16 - 20).collect();
        let rgb = (0..18).map(|j| (i * 18 + j) as u8).collect();
        let clear = (0..18).map(|j| 200 - (i * 18 + j) as u8).collect();
        let mut depth: Vec<f32> = (0..6).map(|j| i as f32 + j as f32 * 0.25).collect();
        depth[5] = f32::NAN;
        (radar, rgb, clear, depth)
    }

    #[test]
    fn a_split_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let m = meta(3, RadarKind::Raw);
        let mut w = SplitWriter::create(dir.path(), m.clone(), &[2, 2]).unwrap();
        for i in 0..3 {
            let (radar, rgb, clear, depth) = frame_values(i);
            w.push(&Frame {
                radar: Radar::Raw(&radar),
                rgb: &rgb,
                clear: &clear,
                depth: &depth,
                smoke: [400.0 + i as f32, 0.1, 0.9],
                intrinsics: [2.0, 2.0, 1.5, 1.0],
                building: 7,
                frame: i * 5,
            })
            .unwrap();
        }
        w.finish().unwrap();

        let open = |a: Array| {
            let array = FrameArray::open(&dir.path().join(a.file())).unwrap();
            assert_eq!((array.frames(), array.descr()), (3, a.descr()), "{a:?}");
            array
        };
        let read = |array: &FrameArray, i: u64| {
            let mut buf = vec![0u8; array.frame_bytes()];
            array.read(i, &mut buf).unwrap();
            buf
        };
        let radar = open(Array::Radar(RadarKind::Raw));
        let (rgb, depth, frame) = (open(Array::Rgb), open(Array::Depth), open(Array::Frame));
        assert_eq!(radar.frame_shape(), [2, 2]);
        assert_eq!(rgb.frame_shape(), [2, 3, 3]);
        assert_eq!(frame.frame_shape(), [] as [u64; 0]);
        for a in [
            Array::Clear,
            Array::Smoke,
            Array::Intrinsics,
            Array::Building,
        ] {
            open(a);
        }
        for i in 0..3 {
            let (want_radar, want_rgb, _, want_depth) = frame_values(i);
            let got: Vec<i16> = read(&radar, i)
                .chunks(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect();
            assert_eq!(got, want_radar);
            assert_eq!(read(&rgb, i), want_rgb);
            let got: Vec<f32> = read(&depth, i)
                .chunks(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            assert_eq!(got[..5], want_depth[..5]);
            assert!(got[5].is_nan());
            assert_eq!(read(&frame, i), (i * 5).to_le_bytes());
        }
        let text = std::fs::read_to_string(dir.path().join(META_FILE)).unwrap();
        assert_eq!(serde_json::from_str::<Meta>(&text).unwrap(), m);
        assert!(text.contains("\"format\": \"gradeflow-sim-v1\""), "{text}");
    }

    #[test]
    fn a_wrong_frame_or_count_is_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = SplitWriter::create(dir.path(), meta(2, RadarKind::Spectrum), &[4]).unwrap();
        let (_, rgb, clear, depth) = frame_values(0);
        let mut f = Frame {
            radar: Radar::Spectrum(&[0.0; 4]),
            rgb: &rgb,
            clear: &clear,
            depth: &depth,
            smoke: [0.0; 3],
            intrinsics: [0.0; 4],
            building: 0,
            frame: 0,
        };
        f.depth = &depth[..5];
        let err = w.push(&f).unwrap_err().to_string();
        assert!(
            err.contains("depth.npy")
                && err.contains("a frame of 5 values, the array's frames have 6"),
            "{err}"
        );
        f.depth = &depth;
        f.radar = Radar::Raw(&[0; 4]);
        assert!(w.push(&f).unwrap_err().to_string().contains("other kind"));
        f.radar = Radar::Spectrum(&[0.0; 4]);
        w.push(&f).unwrap();
        let err = w.finish().unwrap_err().to_string();
        assert!(
            err.contains("1 of the split's 2 frames were written"),
            "{err}"
        );
    }
}
