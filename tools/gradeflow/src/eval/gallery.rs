//! The gallery of `gradeflow eval`: before the run, the frames to show are chosen from the
//! split alone ([`plan`]) and the metrics node is told to keep their depth maps; after it,
//! each condition's frames are drawn with the split's two images ([`draw`]) into
//! `gallery/<condition>.png`, listed in `gallery/index.md`.
//!
//! The metrics node keeps the maps because it is the one node that holds every method's
//! depth of a frame at once, aligned and exactly as scored; the split holds the images.

use super::blocks::read_all;
use anyhow::{Context, Result};
use gradeflow_dataset::FrameArray;
use gradeflow_dataset::format::Array;
use gradeflow_eval::Condition;
use gradeflow_eval::gallery::{self, DEPTH_PANELS, Row};
use std::fmt::Write as _;
use std::path::Path;

/// Frames shown per condition.
pub const PER_CONDITION: usize = 3;

/// The gallery's directory in the output, and where the kept maps go meanwhile.
pub const DIR: &str = "gallery";
const ARRAYS: &str = "arrays";

/// The chosen frames: per condition, frame ids (the dataset node's, from 0 at `start`)
/// with their split index and building.
pub struct Plan {
    conditions: Vec<(Condition, Vec<Chosen>)>,
}

struct Chosen {
    frame: u64,
    index: u64,
    building: u64,
}

/// Choose up to [`PER_CONDITION`] frames per condition among the `count` frames the run
/// replays from split index `start`, conditions from the IR column as the metrics node
/// stratifies (`clear_below` its param).
pub fn plan(split: &Path, start: u64, count: u64, clear_below: f32) -> Result<Plan> {
    let buildings: Vec<u64> = read_all(split, Array::Building)?;
    let smoke: Vec<f32> = read_all(split, Array::Smoke)?;
    let range = start as usize..((start + count) as usize).min(buildings.len());
    let conditions: Vec<Condition> = smoke[range.start * 3..range.end * 3]
        .chunks(3)
        .map(|s| Condition::from_ir(s[0], clear_below))
        .collect();
    let chosen = gallery::choose(&conditions, &buildings[range.clone()], PER_CONDITION);
    Ok(Plan {
        conditions: chosen
            .into_iter()
            .map(|(c, frames)| {
                let frames = frames
                    .into_iter()
                    .map(|i| Chosen {
                        frame: i as u64,
                        index: start + i as u64,
                        building: buildings[range.start + i],
                    })
                    .collect();
                (c, frames)
            })
            .collect(),
    })
}

impl Plan {
    /// The frame ids the metrics node keeps.
    pub fn frames(&self) -> Vec<u64> {
        let mut f: Vec<u64> = self
            .conditions
            .iter()
            .flat_map(|(_, c)| c.iter().map(|c| c.frame))
            .collect();
        f.sort_unstable();
        f
    }

    /// Where the metrics node keeps the maps.
    pub fn arrays(out: &Path) -> std::path::PathBuf {
        out.join(DIR).join(ARRAYS)
    }
}

/// A kept map, `None` where the graph has no such method.
fn kept(dir: &Path, name: &str) -> Result<Option<Vec<f32>>> {
    let path = dir.join(format!("{name}.npy"));
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(None);
    };
    let npy = npyz::NpyFile::new(&bytes[..]).with_context(|| path.display().to_string())?;
    Ok(Some(
        npy.into_vec::<f32>()
            .with_context(|| path.display().to_string())?,
    ))
}

/// Draw every condition's row of the plan, write the index, and drop the kept maps.
pub fn draw(plan: &Plan, split: &Path, out: &Path) -> Result<()> {
    let open = |a: Array| {
        let p = split.join(a.file());
        FrameArray::open(&p).with_context(|| p.display().to_string())
    };
    let (clear, smoky) = (open(Array::Clear)?, open(Array::Rgb)?);
    let shape = clear.frame_shape();
    let (h, w) = (shape[0] as usize, shape[1] as usize);
    let dir = out.join(DIR);
    let arrays = Plan::arrays(out);
    let mut index = String::from(
        "# Gallery\n\nPer condition, frames chosen from the split before the run (the middle frame of each building's run of that condition, buildings in turn): RGB (clear) | RGB (smoky) | ground truth | CFAR | radar_depth | decoded_radar | GRADE | |GRADE − truth|. Depths share the row's ground-truth scale (viridis, black: no depth); the error map runs from 0 to its 99th percentile (inferno). Grey: the graph has no such method.\n\n",
    );
    for (condition, frames) in &plan.conditions {
        let mut rows = Vec::new();
        for c in frames {
            let read = |a: &FrameArray| -> Result<Vec<u8>> {
                let mut v = vec![0u8; a.frame_bytes()];
                a.read(c.index, &mut v)?;
                Ok(v)
            };
            let kept_dir = arrays.join(c.frame.to_string());
            let depths = DEPTH_PANELS
                .iter()
                .map(|n| kept(&kept_dir, n))
                .collect::<Result<Vec<_>>>()?;
            if depths[0].is_none() {
                // Not scored: past the frames the run replayed.
                continue;
            }
            rows.push(Row {
                label: format!(
                    "frame {} (split index {}), building {}",
                    c.frame, c.index, c.building
                ),
                clear: read(&clear)?,
                smoky: read(&smoky)?,
                depths,
            });
        }
        if rows.is_empty() {
            continue;
        }
        let file = format!("{}.png", condition.name());
        gallery::render(&rows, [h, w], &dir.join(&file))?;
        let _ = writeln!(
            index,
            "## {}\n\n![{} frames]({file})\n",
            condition.name(),
            condition.name()
        );
        for row in &rows {
            let _ = writeln!(index, "- {}", row.label);
        }
        index.push('\n');
    }
    std::fs::write(dir.join("index.md"), index)?;
    // The maps are 128 KiB each; the PNGs are what is kept.
    if arrays.exists() {
        std::fs::remove_dir_all(&arrays)?;
    }
    Ok(())
}
