//! The depth maps and intrinsics of a simulated split (`gradeflow simulate DIR`), for the
//! examples that time the metrics on it.

use gradeflow_metrics::Intrinsics;
use std::path::Path;

/// A split's `depth.npy` `[frames, h, w]` and `intrinsics.npy` `[frames, 4]`.
pub struct Split {
    pub h: usize,
    pub w: usize,
    pub frames: usize,
    depth: Vec<f32>,
    intrinsics: Vec<f32>,
}

fn read_f32(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let npy = npyz::NpyFile::new(&bytes[..]).expect("parse .npy");
    let shape = npy.shape().to_vec();
    (shape, npy.into_vec::<f32>().expect("float32 .npy"))
}

impl Split {
    /// The split named on `example`'s command line (`DIR [FRAMES]`) and how many of its frames
    /// to time: FRAMES (`default_frames` if not given), at most all but the last, since each
    /// frame is compared with the next.
    pub fn from_args(example: &str, default_frames: usize) -> (Split, usize) {
        let mut args = std::env::args().skip(1);
        let dir = args
            .next()
            .unwrap_or_else(|| panic!("usage: {example} DIR [FRAMES]"));
        let frames: usize = args
            .next()
            .map_or(default_frames, |s| s.parse().expect("FRAMES"));
        let split = Split::open(Path::new(&dir));
        let n = (split.frames - 1).min(frames);
        (split, n)
    }

    /// The split in `dir`.
    pub fn open(dir: &Path) -> Split {
        let (shape, depth) = read_f32(&dir.join("depth.npy"));
        let (_, intrinsics) = read_f32(&dir.join("intrinsics.npy"));
        Split {
            h: shape[1] as usize,
            w: shape[2] as usize,
            frames: shape[0] as usize,
            depth,
            intrinsics,
        }
    }

    /// Frame `i`'s ground-truth depth, `[h, w]`.
    pub fn depth(&self, i: usize) -> &[f32] {
        let n = self.h * self.w;
        &self.depth[i * n..(i + 1) * n]
    }

    /// Frame `i`'s intrinsics.
    pub fn intrinsics(&self, i: usize) -> Intrinsics {
        Intrinsics::from_slice(&self.intrinsics[i * 4..i * 4 + 4]).expect("intrinsics")
    }
}
