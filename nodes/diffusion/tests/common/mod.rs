//! What the diffusion node's test binaries share: the shipped models, a copy of them to
//! alter, and starting the node in process. Each binary uses part of it.
#![allow(dead_code)]

use gradeflow_core::prelude::*;
use gradeflow_core::testing::{NodeTest, Run, refusal};
use gradeflow_diffusion::{run, validate};
use std::path::{Path, PathBuf};

pub const H: usize = 128;
pub const W: usize = 256;
pub const DEPTH: [u64; 2] = [H as u64, W as u64];

/// The repository root: the graph directory the default `models` path is relative to.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub fn models() -> PathBuf {
    root().join("models/grade-sim")
}

/// A temporary copy of the shipped model directory, for tests that alter a file of it.
pub fn copy_of_models() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for f in std::fs::read_dir(models()).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, dir.path().join(f.file_name().unwrap())).unwrap();
        }
    }
    dir
}

/// The node's checks, then its body, on `test`.
pub fn start(test: NodeTest) -> Result<Run> {
    test.run_validated(validate, run)
}

/// The message of a refusal at start, which is never restarted into.
pub fn refused(test: NodeTest) -> String {
    refusal(start(test.end("radar_depth")))
}
