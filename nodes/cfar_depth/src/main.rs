//! `gradeflow-cfar-depth`: the classical depth baseline. Input `raw` (the radar node's
//! frame), output `depth` f32 [H, W] metres (NaN = no return) in the camera's pinhole grid:
//! the learned depth models' contract, so either can be wired in.

use gradeflow_cfar_depth::{CfarDepth, CfarKind, CfarParams, Grid, depth_image};
use gradeflow_core::prelude::*;
use gradeflow_radar::FmcwConfig;
use num_complex::Complex32;
use std::process::ExitCode;

#[derive(Params)]
struct CfarDepthParams {
    /// caso (smallest-of) or ca (cell-averaging)
    #[param(default = "caso", one_of = ["caso", "ca"])]
    cfar: String,
    /// training cells per side: [range, doppler]
    #[param(min = 0.0, default = pair(CfarParams::default().train))]
    train: [usize; 2],
    /// guard cells per side: [range, doppler]
    #[param(min = 0.0, default = pair(CfarParams::default().guard))]
    guard: [usize; 2],
    /// power over noise: [range, doppler]
    #[param(above = 0.0, default = pair(CfarParams::default().threshold).map(f64::from))]
    threshold: [f32; 2],
    #[param(min = 1.0, default = 256)]
    width: usize,
    #[param(min = 1.0, default = 128)]
    height: usize,
    /// the camera's horizontal field of view
    #[param(above = 0.0, below = 180.0, default = 90.0)]
    hfov_deg: f32,
    /// pixels each point covers around it
    #[param(min = 0.0, default = 2)]
    splat: usize,
    /// fill holes from the nearest point in the row
    #[param(default = true)]
    fill: bool,
}

fn pair<T>((a, b): (T, T)) -> [T; 2] {
    [a, b]
}

fn main() -> ExitCode {
    let radar = FmcwConfig::grt_indoor();
    let raw: Vec<Dim> = radar
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    let contract = Contract::new(
        "gradeflow-cfar-depth",
        "CFAR point cloud projected into the camera's depth grid",
    )
    .params::<CfarDepthParams>()
    .input(PortContract::new("raw").dtype(DType::C32).shape(raw))
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    );
    run_node(contract, |ctx| {
        let p: CfarDepthParams = ctx.params()?;
        let kind = match p.cfar.as_str() {
            "caso" => CfarKind::SmallestOf,
            "ca" => CfarKind::CellAveraging,
            other => {
                return Err(Error::Param {
                    name: "cfar".into(),
                    message: format!("{other:?}: use caso or ca"),
                });
            }
        };
        let [train, guard] = [p.train, p.guard].map(|[a, b]| (a, b));
        let params = CfarParams {
            kind,
            train,
            guard,
            threshold: (p.threshold[0], p.threshold[1]),
            ..CfarParams::default()
        };
        let (w, h) = (p.width, p.height);
        let fx = w as f32 / 2.0 / (p.hfov_deg.to_radians() / 2.0).tan();
        let grid = Grid {
            width: w,
            height: h,
            fx,
            fy: fx,
            cx: w as f32 / 2.0,
            cy: h as f32 / 2.0,
        };
        let (splat, fill) = (p.splat, p.fill);
        let mut cfar = CfarDepth::new(radar.clone(), params)
            .context(ErrorKind::Configuration, "cannot set up CFAR")?;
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
