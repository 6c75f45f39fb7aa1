//! The split's facts `frames.jsonl` needs for block statistics: each scored frame's
//! building and smoke episode, derived from the split's `building.npy` and `smoke.npy`
//! after the run (the metrics node scores frames and knows nothing of buildings).

use anyhow::{Context, Result, bail};
use gradeflow_dataset::FrameArray;
use gradeflow_dataset::format::Array;
use gradeflow_eval::{FrameRecord, episode};
use std::path::Path;

/// Every value of a per-frame array of `split`, as `T` (its element type).
pub(super) fn read_all<T: bytemuck::Pod + Default + Clone>(
    split: &Path,
    array: Array,
) -> Result<Vec<T>> {
    let path = split.join(array.file());
    let a = FrameArray::open(&path).with_context(|| path.display().to_string())?;
    if a.descr() != array.descr() {
        bail!(
            "{}: holds {}, not {}",
            path.display(),
            a.descr(),
            array.descr()
        );
    }
    let per = a.frame_bytes() / std::mem::size_of::<T>();
    let mut all = vec![T::default(); per * a.frames() as usize];
    for (i, chunk) in all.chunks_mut(per).enumerate() {
        a.read(i as u64, bytemuck::cast_slice_mut(chunk))
            .with_context(|| path.display().to_string())?;
    }
    Ok(all)
}

/// Rewrite `frames` with each record's building and episode. The dataset node numbers the
/// frames it replays from 0 at split index `start`.
pub fn annotate(frames: &Path, split: &Path, start: u64) -> Result<()> {
    let buildings: Vec<u64> = read_all(split, Array::Building)?;
    let smoke: Vec<f32> = read_all(split, Array::Smoke)?;
    // Column 1 of smoke.npy: the extinction β; smoke is any β > 0.
    let smoky: Vec<bool> = smoke.chunks(3).map(|s| s[1] > 0.0).collect();
    if smoky.len() != buildings.len() {
        bail!(
            "{}: building.npy has {} frames, smoke.npy {}",
            split.display(),
            buildings.len(),
            smoky.len()
        );
    }
    let blocks = episode::blocks(&buildings, &smoky);
    let text = std::fs::read_to_string(frames)?;
    let mut out = String::with_capacity(text.len() + 40 * blocks.len());
    for (n, line) in text.lines().enumerate() {
        let mut r = FrameRecord::from_line(line)
            .with_context(|| format!("{}:{}", frames.display(), n + 1))?;
        let i = (start + r.frame) as usize;
        let Some(b) = blocks.get(i) else {
            bail!(
                "{}:{}: frame {} is past the split's {} frames",
                frames.display(),
                n + 1,
                r.frame,
                blocks.len()
            );
        };
        (r.building, r.episode) = (Some(b.building), Some(b.episode));
        out.push_str(&r.to_line()?);
        out.push('\n');
    }
    std::fs::write(frames, out)?;
    Ok(())
}
