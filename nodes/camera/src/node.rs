//! The `gradeflow-camera` node: its [`contract`] and its body [`run`]. `sim` renders the
//! radar's scene (same building, same frame id) through a pinhole camera mounted with the
//! radar, with smoke. `replay` plays an image sequence matched to a recorded radar session:
//! each radar frame takes the nearest image within `tolerance_ms` (50, as in the paper) and
//! keeps the radar frame's id; radar frames without one get no image (counted and logged).
//! Replay publishes `rgb` only.
//!
//! Outputs, all carrying the frame id of the radar frame they match:
//! `rgb` u8 [H, W, 3] through smoke; `clear` u8 [H, W, 3] without; `depth` f32 [H, W]
//! metres (NaN = invalid); `intrinsics` f32 [4] = fx, fy, cx, cy; `smoke` f32 [3] =
//! IR particle reading, mean extinction β (1/m), mean transmission.

use crate::replay::{ImageSequence, read_timestamps};
use crate::{Camera, Intrinsics};
use gradeflow_core::prelude::*;
use gradeflow_scene::Building;
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct CameraParams {
    /// sim: render the simulated scene; replay: recorded images matched to a radar session
    #[param(default = "sim", one_of = ["sim", "replay"])]
    pub mode: String,
    /// frames per second
    #[param(min = 0.0, default = 10.0)]
    pub rate_hz: f64,
    /// building seed (use the radar's)
    #[param(min = 0.0, default = 0)]
    pub building: u64,
    /// scene time per frame id (use the radar's)
    #[param(above = 0.0, default = 10.0)]
    pub scene_fps: f64,
    /// image width in pixels
    #[param(min = 1.0, default = 256)]
    pub width: u32,
    /// image height in pixels
    #[param(min = 1.0, default = 128)]
    pub height: u32,
    /// horizontal field of view
    #[param(above = 0.0, below = 180.0, default = 90.0)]
    pub hfov_deg: f32,
    /// depth beyond this is invalid (the radar's range)
    #[param(above = 0.0, default = 11.18)]
    pub max_depth: f32,
    /// peak smoke extinction in 1/m; 0 = never smoky
    #[param(min = 0.0, default = crate::MAX_BETA as f64)]
    pub max_beta: f32,
    /// replay: directory of PNG/JPEG images with a `ts` file
    #[param(path)]
    pub path: Option<PathBuf>,
    /// replay: the radar session's `ts` file the images are matched to
    #[param(path)]
    pub radar_ts: Option<PathBuf>,
    /// replay: largest radar–image time difference
    #[param(min = 0.0, default = 50.0)]
    pub tolerance_ms: f64,
    /// replay: 1 = recorded speed, 0 = as fast as possible
    #[param(min = 0.0, default = 1.0)]
    pub speed: f64,
    /// replay: start over at the end
    #[param(default = false)]
    pub r#loop: bool,
}

/// What the node accepts and produces: `rgb`, and the optional `clear`, `depth`,
/// `intrinsics` and `smoke` a graph may declare.
pub fn contract() -> Contract {
    let hw = |c: u64| {
        vec![
            Dim::Symbol("H".into()),
            Dim::Symbol("W".into()),
            Dim::Fixed(c),
        ]
    };
    Contract::new(
        "gradeflow-camera",
        "RGB, ground-truth depth and smoke reading of the simulated scene",
    )
    .params::<CameraParams>()
    .output(PortContract::new("rgb").dtype(DType::U8).shape(hw(3)))
    .output(
        PortContract::new("clear")
            .dtype(DType::U8)
            .shape(hw(3))
            .optional(),
    )
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())])
            .optional(),
    )
    .output(
        PortContract::new("intrinsics")
            .dtype(DType::F32)
            .shape(vec![Dim::Fixed(4)])
            .optional(),
    )
    .output(
        PortContract::new("smoke")
            .dtype(DType::F32)
            .shape(vec![Dim::Fixed(3)])
            .optional(),
    )
}

/// Render (`sim`) or replay (`replay`) frames until stopped, at the frame limit, or at the
/// end of a replay that does not loop.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let p: CameraParams = ctx.params()?;
    match p.mode.as_str() {
        "sim" => run_sim(ctx, &p),
        "replay" => run_replay(ctx, &p),
        other => Err(Error::Param {
            name: "mode".into(),
            message: format!("unknown mode {other:?} (sim, replay)"),
        }),
    }
}

fn run_sim(ctx: &mut NodeContext, p: &CameraParams) -> Result<()> {
    let (w, h) = (p.width as usize, p.height as usize);
    let k = Intrinsics::with_hfov(w, h, p.hfov_deg);
    let camera = Camera::new(k, p.max_depth);
    let building = Building::generate(p.building);
    let (fps, max_beta) = (p.scene_fps, p.max_beta);
    let rgb = ctx.output("rgb")?;
    let depth = ctx.optional_output("depth")?;
    let intrinsics = ctx.optional_output("intrinsics")?;
    let smoke_out = ctx.optional_output("smoke")?;
    let clear = ctx.optional_output("clear")?;
    let camera = if clear.is_some() {
        camera
    } else {
        camera.without_clear_view()
    };
    let (hu, wu) = (h as u64, w as u64);
    let mut pacer = ctx.pacer(p.rate_hz);
    while let Some(mut meta) = ctx.next_frame(&mut pacer) {
        let scene = building.snapshot(meta.frame_id, fps, camera.max_depth + 1.0);
        let (smoke, r) = camera.render_scheduled(&scene, max_beta);
        if smoke.beta > 0.0 {
            meta.flags |= flags::DEGRADED;
        }
        rgb.publish_slice(meta, &[hu, wu, 3], &r.rgb)?;
        if let Some(o) = &clear {
            let pixels = r
                .clear
                .as_ref()
                .expect("the camera renders the clear view when asked");
            o.publish_slice(meta, &[hu, wu, 3], pixels)?;
        }
        if let Some(o) = &depth {
            o.publish_slice(meta, &[hu, wu], &r.depth)?;
        }
        if let Some(o) = &intrinsics {
            o.publish_slice(meta, &[4], &k.as_array())?;
        }
        if let Some(o) = &smoke_out {
            o.publish_slice(meta, &[3], &[r.ir, smoke.beta, r.mean_transmission])?;
        }
    }
    Ok(())
}

fn run_replay(ctx: &mut NodeContext, p: &CameraParams) -> Result<()> {
    let param_err = |name: &str, message: String| Error::Param {
        name: name.into(),
        message,
    };
    for extra in ["clear", "depth", "intrinsics", "smoke"] {
        if ctx.spec().outputs.contains_key(extra) {
            return Err(param_err(
                "mode",
                format!("replay provides only `rgb`; remove output {extra:?}"),
            ));
        }
    }
    let (Some(path), Some(radar_ts)) = (&p.path, &p.radar_ts) else {
        return Err(param_err(
            "path",
            "replay needs `path` (images) and `radar_ts` (the radar session's ts)".into(),
        ));
    };
    let seq = ImageSequence::open(path).map_err(|e| param_err("path", e.to_string()))?;
    let radar = read_timestamps(radar_ts).map_err(|e| param_err("radar_ts", e.to_string()))?;
    if radar.is_empty() {
        return Err(param_err("radar_ts", "no radar timestamps".into()));
    }
    let (w, h) = (p.width, p.height);
    let tolerance = p.tolerance_ms / 1e3;
    let rgb = ctx.output("rgb")?;
    let mut clock = ctx.replay_clock(radar.clone(), 0.05, p.speed, p.r#loop);
    let (mut replayed, mut unmatched) = (0u64, 0u64);
    while let Some((id, i)) = ctx.next_record(&mut clock) {
        replayed = id + 1;
        match seq.nearest(radar[i], tolerance) {
            Some(k) => {
                let pixels = seq
                    .load(k, w, h)
                    .map_err(|e| param_err("path", e.to_string()))?;
                rgb.publish_slice(
                    FrameMeta::acquired_now(id),
                    &[h as u64, w as u64, 3],
                    &pixels,
                )?;
            }
            None => {
                unmatched += 1;
                tracing::warn!(
                    "radar frame {id}: no image within {:.0} ms ({unmatched} so far)",
                    tolerance * 1e3
                );
            }
        }
    }
    tracing::info!("replayed {replayed} radar frames, {unmatched} without an image");
    Ok(())
}
