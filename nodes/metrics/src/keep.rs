//! Kept frames: a few frames' ground truth and predictions written as .npy, so that
//! `gradeflow eval` can draw its gallery from exactly the maps that were scored. The node
//! is the one place that holds every method's depth of a frame at once.

use gradeflow_core::prelude::*;
use npyz::WriterBuilder;
use std::path::Path;

/// Write `values` ([h, w], metres) to `<dir>/<name>.npy`.
pub fn save(dir: &Path, name: &str, values: &[f32], [h, w]: [usize; 2]) -> Result<()> {
    let path = dir.join(format!("{name}.npy"));
    let fail = |message: String| Error::Param {
        name: "keep_dir".into(),
        message: format!("cannot write {}: {message}", path.display()),
    };
    if values.len() != h * w {
        return Err(Error::Port(format!(
            "`{name}` has {} values, the ground truth [{h}, {w}]",
            values.len()
        )));
    }
    std::fs::create_dir_all(dir).map_err(|e| fail(e.to_string()))?;
    let file = std::fs::File::create(&path).map_err(|e| fail(e.to_string()))?;
    let mut out = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&[h as u64, w as u64])
        .writer(std::io::BufWriter::new(file))
        .begin_nd()
        .map_err(|e| fail(e.to_string()))?;
    out.extend(values.iter().copied())
        .map_err(|e| fail(e.to_string()))?;
    out.finish().map_err(|e| fail(e.to_string()))
}
