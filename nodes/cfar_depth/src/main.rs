//! `gradeflow-cfar-depth`: the classical depth baseline. Input `raw` (the radar node's
//! frame), output `depth` f32 [H, W] metres (NaN = no return) in the camera's pinhole grid:
//! the learned depth models' contract, so either can be wired in.

use gradeflow_cfar_depth::{CfarDepth, CfarKind, CfarParams, Grid, depth_image};
use gradeflow_core::prelude::*;
use gradeflow_radar::FmcwConfig;
use num_complex::Complex32;
use std::process::ExitCode;

fn main() -> ExitCode {
    let radar = FmcwConfig::grt_indoor();
    let raw: Vec<Dim> = radar
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    let d = CfarParams::default();
    let contract = Contract::new(
        "gradeflow-cfar-depth",
        "CFAR point cloud projected into the camera's depth grid",
    )
    .param(
        ParamContract::string("cfar")
            .default("caso")
            .help("caso (smallest-of) or ca (cell-averaging)"),
    )
    .param(
        ParamContract::array("train")
            .min(0.0)
            .default([d.train.0, d.train.1])
            .help("training cells per side: [range, doppler]"),
    )
    .param(
        ParamContract::array("guard")
            .min(0.0)
            .default([d.guard.0, d.guard.1])
            .help("guard cells per side: [range, doppler]"),
    )
    .param(
        ParamContract::array("threshold")
            .above(0.0)
            .default([d.threshold.0, d.threshold.1])
            .help("power over noise: [range, doppler]"),
    )
    .param(ParamContract::int("width").min(1.0).default(256))
    .param(ParamContract::int("height").min(1.0).default(128))
    .param(
        ParamContract::float("hfov_deg")
            .above(0.0)
            .below(180.0)
            .default(90.0)
            .help("the camera's horizontal field of view"),
    )
    .param(
        ParamContract::int("splat")
            .min(0.0)
            .default(2)
            .help("pixels each point covers around it"),
    )
    .param(
        ParamContract::bool("fill")
            .default(true)
            .help("fill holes from the nearest point in the row"),
    )
    .input(PortContract::new("raw").dtype(DType::C32).shape(raw))
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    );
    run_node(contract, |ctx| {
        let kind = match ctx.param::<String>("cfar")?.as_str() {
            "caso" => CfarKind::SmallestOf,
            "ca" => CfarKind::CellAveraging,
            other => {
                return Err(Error::Param {
                    name: "cfar".into(),
                    message: format!("{other:?}: use caso or ca"),
                });
            }
        };
        let pair = |name: &str| -> Result<(usize, usize)> {
            let v: [usize; 2] = ctx.param(name)?;
            Ok((v[0], v[1]))
        };
        let threshold: [f32; 2] = ctx.param("threshold")?;
        let params = CfarParams {
            kind,
            train: pair("train")?,
            guard: pair("guard")?,
            threshold: (threshold[0], threshold[1]),
            ..d
        };
        let (w, h): (usize, usize) = (ctx.param("width")?, ctx.param("height")?);
        let fx = w as f32 / 2.0 / (ctx.param::<f32>("hfov_deg")?.to_radians() / 2.0).tan();
        let grid = Grid {
            width: w,
            height: h,
            fx,
            fy: fx,
            cx: w as f32 / 2.0,
            cy: h as f32 / 2.0,
        };
        let (splat, fill): (usize, bool) = (ctx.param("splat")?, ctx.param("fill")?);
        let mut cfar =
            CfarDepth::new(radar.clone(), params).map_err(|e| Error::Usage(e.to_string()))?;
        let out = ctx.output("depth")?;
        let mut inputs = ctx.inputs()?;
        while let Some(set) = inputs.recv()? {
            let frame = set.get("raw")?.as_slice::<Complex32>()?;
            let points = cfar.detect(frame).map_err(|e| Error::Port(e.to_string()))?;
            out.publish_typed::<f32>(set.meta(), &[h as u64, w as u64], |dst| {
                depth_image(&points, &grid, splat, fill, dst)
            })?;
        }
        Ok(())
    })
}
