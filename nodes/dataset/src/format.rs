//! The split format (documented in `docs/frontend.md`), declared once for the writer and the
//! reader: a directory of `.npy` arrays with the frame as the leading axis, plus `meta.json`.
//!
//! - `radar.npy`: int16 `[N, 64, 3, 4, 512]` raw IIQQ frames as the DCA1000 delivers them,
//!   or float32 `[N, 64, 2, 8, 256, 2]`, the `fft` node's output ([`RadarKind`]);
//! - `rgb.npy` / `clear.npy`: uint8 `[N, H, W, 3]` with and without smoke;
//! - `depth.npy`: float32 `[N, H, W]` z-depth in metres, NaN = invalid;
//! - `smoke.npy`: float32 `[N, 3]` IR reading, extinction β (1/m), mean transmission;
//! - `intrinsics.npy`: float32 `[N, 4]` fx, fy, cx, cy;
//! - `building.npy`, `frame.npy`: uint64 `[N]`, the building seed and frame id.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The format's name in `meta.json`.
pub const FORMAT: &str = "gradeflow-sim-v1";

/// The metadata file of a split.
pub const META_FILE: &str = "meta.json";

/// The columns of `smoke.npy`.
pub const SMOKE_COLUMNS: [&str; 3] = ["ir", "beta_per_m", "mean_transmission"];

/// What `radar.npy` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RadarKind {
    /// int16 IIQQ raw frames (786 KiB a frame).
    Raw,
    /// float32 magnitude/phase spectrum (2 MiB a frame).
    Spectrum,
}

/// One array of a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Array {
    /// Radar frames, raw or spectra.
    Radar(RadarKind),
    /// Camera images with smoke.
    Rgb,
    /// The same images without smoke.
    Clear,
    /// Ground-truth z-depth.
    Depth,
    /// The smoke reading, [`SMOKE_COLUMNS`].
    Smoke,
    /// The camera intrinsics.
    Intrinsics,
    /// The building seed of each frame.
    Building,
    /// The scene frame id of each frame.
    Frame,
}

impl Array {
    /// The array's file in the split directory.
    pub fn file(self) -> &'static str {
        match self {
            Array::Radar(_) => "radar.npy",
            Array::Rgb => "rgb.npy",
            Array::Clear => "clear.npy",
            Array::Depth => "depth.npy",
            Array::Smoke => "smoke.npy",
            Array::Intrinsics => "intrinsics.npy",
            Array::Building => "building.npy",
            Array::Frame => "frame.npy",
        }
    }

    /// numpy's type string of its elements (what [`crate::FrameArray::descr`] reads back).
    pub fn descr(self) -> &'static str {
        match self {
            Array::Radar(RadarKind::Raw) => "<i2",
            Array::Rgb | Array::Clear => "|u1",
            Array::Radar(RadarKind::Spectrum) | Array::Depth | Array::Smoke | Array::Intrinsics => {
                "<f4"
            }
            Array::Building | Array::Frame => "<u8",
        }
    }
}

/// `meta.json`: what a split holds and how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// [`FORMAT`].
    pub format: String,
    /// Frames in every array.
    pub frames: u64,
    /// The building seeds, in the order their frames come.
    pub buildings: Vec<u64>,
    /// Frame ids advance by this much between samples of a building.
    pub frame_stride: u64,
    /// Frame ids per second of scene time.
    pub scene_fps: f64,
    /// The radar array.
    pub radar: RadarMeta,
    /// The camera arrays.
    pub camera: CameraMeta,
    /// The smoke schedule and reading.
    pub smoke: SmokeMeta,
}

/// `meta.json`'s `radar`: what `radar.npy` holds and the configuration it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadarMeta {
    /// The file, [`Array::file`] of the radar.
    pub array: String,
    /// Raw frames or spectra.
    pub kind: RadarKind,
    /// The radar configuration's name.
    pub config: String,
    /// Range bin size (m).
    pub range_resolution_m: f64,
    /// Unambiguous range (m).
    pub max_range_m: f64,
    /// Doppler bin size (m/s).
    pub velocity_resolution_mps: f64,
    /// How a spectrum frame is laid out (written for both kinds).
    pub spectrum: SpectrumMeta,
}

/// How a spectrum frame is laid out and scaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpectrumMeta {
    /// The axes of a frame.
    pub layout: String,
    /// How magnitudes are scaled.
    pub magnitude: String,
    /// How phases are scaled.
    pub phase: String,
}

/// `meta.json`'s `camera`: image size and intrinsics (pixels).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraMeta {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Focal length along x.
    pub fx: f32,
    /// Focal length along y.
    pub fy: f32,
    /// Principal point, x.
    pub cx: f32,
    /// Principal point, y.
    pub cy: f32,
    /// What a depth value means.
    pub depth: String,
}

/// `meta.json`'s `smoke`: the schedule's peak and how `smoke.npy` reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmokeMeta {
    /// Peak extinction of the schedule (1/m).
    pub max_beta: f32,
    /// [`SMOKE_COLUMNS`].
    pub columns: Vec<String>,
    /// Each stratum's IR range.
    pub strata: BTreeMap<String, String>,
}

impl RadarMeta {
    /// The radar entry of a split whose radar is `kind`, from configuration `config`.
    pub fn new(
        kind: RadarKind,
        config: &str,
        range_resolution_m: f64,
        max_range_m: f64,
        velocity_resolution_mps: f64,
    ) -> RadarMeta {
        RadarMeta {
            array: Array::Radar(kind).file().into(),
            kind,
            config: config.into(),
            range_resolution_m,
            max_range_m,
            velocity_resolution_mps,
            spectrum: SpectrumMeta {
                layout: "[doppler, elevation, azimuth, range, (magnitude, phase)]".into(),
                magnitude: "linear × 1e-3".into(),
                phase: "angle mod 2π / 2π".into(),
            },
        }
    }
}

impl CameraMeta {
    /// A `width` × `height` camera with intrinsics `[fx, fy, cx, cy]` in pixels.
    pub fn new(width: usize, height: usize, [fx, fy, cx, cy]: [f32; 4]) -> CameraMeta {
        CameraMeta {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            depth: "z-depth in metres, NaN = invalid (beyond max range or no return)".into(),
        }
    }
}

impl SmokeMeta {
    /// Smoke up to `max_beta` (1/m), stratified by the IR reading as the metrics node does.
    pub fn new(max_beta: f32) -> SmokeMeta {
        SmokeMeta {
            max_beta,
            columns: SMOKE_COLUMNS.map(String::from).to_vec(),
            strata: [
                ("light", "ir < 2000"),
                ("medium", "2000 <= ir < 4000"),
                ("heavy", "ir >= 4000"),
            ]
            .into_iter()
            .map(|(k, v)| (k.into(), v.into()))
            .collect(),
        }
    }
}

impl Meta {
    /// `meta.json` as written: keys sorted, as in splits written before the format had a
    /// type of its own.
    pub fn to_json(&self) -> serde_json::Result<String> {
        serde_json::to_string_pretty(&serde_json::to_value(self)?)
    }
}
