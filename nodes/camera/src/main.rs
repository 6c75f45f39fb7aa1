//! `gradeflow-camera`: the camera source. `sim` renders the radar's scene (same building,
//! same frame id) through a pinhole camera mounted with the radar, with smoke.
//!
//! Outputs, all carrying the frame id of the radar frame they match:
//! `rgb` u8 [H, W, 3] through smoke; `clear` u8 [H, W, 3] without; `depth` f32 [H, W]
//! metres (NaN = invalid); `intrinsics` f32 [4] = fx, fy, cx, cy; `smoke` f32 [3] =
//! IR particle reading, mean extinction β (1/m), mean transmission.

use gradeflow_camera::{Camera, Intrinsics, Smoke};
use gradeflow_core::prelude::*;
use gradeflow_scene::Building;
use std::process::ExitCode;

fn main() -> ExitCode {
    let hw = |c: u64| {
        vec![
            Dim::Symbol("H".into()),
            Dim::Symbol("W".into()),
            Dim::Fixed(c),
        ]
    };
    let contract = Contract::new(
        "gradeflow-camera",
        "RGB, ground-truth depth and smoke reading of the simulated scene",
    )
    .param(ParamContract::string("mode").default("sim").help("sim"))
    .param(
        ParamContract::float("rate_hz")
            .default(10.0)
            .help("frames per second"),
    )
    .param(
        ParamContract::int("building")
            .default(0)
            .help("building seed (use the radar's)"),
    )
    .param(
        ParamContract::float("scene_fps")
            .default(10.0)
            .help("scene time per frame id (use the radar's)"),
    )
    .param(ParamContract::int("width").default(256))
    .param(ParamContract::int("height").default(128))
    .param(
        ParamContract::float("hfov_deg")
            .default(90.0)
            .help("horizontal field of view"),
    )
    .param(
        ParamContract::float("max_depth")
            .default(11.18)
            .help("depth beyond this is invalid (the radar's range)"),
    )
    .param(
        ParamContract::float("max_beta")
            .default(0.32)
            .help("peak smoke extinction in 1/m; 0 = never smoky"),
    )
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
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
    .output(
        PortContract::new("intrinsics")
            .dtype(DType::F32)
            .shape(vec![Dim::Fixed(4)]),
    )
    .output(
        PortContract::new("smoke")
            .dtype(DType::F32)
            .shape(vec![Dim::Fixed(3)]),
    );
    run_node(contract, |ctx| {
        let mode: String = ctx.param("mode")?;
        if mode != "sim" {
            return Err(Error::Param {
                name: "mode".into(),
                message: format!("unknown mode {mode:?} (supported: sim)"),
            });
        }
        let (w, h): (usize, usize) = (ctx.param("width")?, ctx.param("height")?);
        let k = Intrinsics::with_hfov(w, h, ctx.param("hfov_deg")?);
        let camera = Camera::new(k, ctx.param("max_depth")?);
        let building = Building::generate(ctx.param("building")?);
        let (fps, max_beta): (f64, f32) = (ctx.param("scene_fps")?, ctx.param("max_beta")?);
        let rgb = ctx.output("rgb")?;
        let depth = ctx.output("depth")?;
        let intrinsics = ctx.output("intrinsics")?;
        let smoke_out = ctx.output("smoke")?;
        let clear = ctx
            .spec()
            .outputs
            .contains_key("clear")
            .then(|| ctx.output("clear"))
            .transpose()?;
        let (hu, wu) = (h as u64, w as u64);
        let mut pacer = ctx.pacer(ctx.param("rate_hz")?);
        while let Some(mut meta) = ctx.next_frame(&mut pacer) {
            let scene = building.snapshot(meta.frame_id, fps, camera.max_depth + 1.0);
            let smoke = Smoke::for_frame(building.seed, scene.time_s, max_beta);
            let r = camera.render(&scene, &smoke);
            if smoke.beta > 0.0 {
                meta.flags |= flags::DEGRADED;
            }
            rgb.publish_slice(meta, &[hu, wu, 3], &r.rgb)?;
            if let Some(c) = &clear {
                c.publish_slice(meta, &[hu, wu, 3], &r.clear)?;
            }
            depth.publish_slice(meta, &[hu, wu], &r.depth)?;
            intrinsics.publish_slice(meta, &[4], &k.as_array())?;
            smoke_out.publish_slice(meta, &[3], &[r.ir, smoke.beta, r.mean_transmission])?;
        }
        Ok(())
    })
}
