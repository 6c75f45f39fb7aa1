//! The `gradeflow-cfar-depth` node: its [`contract`] and its body [`run`]. Input `raw`
//! (the radar node's frame), output `depth` f32 [H, W] metres (NaN = no return) in the
//! camera's pinhole grid: the learned depth models' contract, so either can be wired in.
//! The optional `detections` is the same image before its holes are filled: the pixels a
//! detection covers, NaN elsewhere (what the diffusion node checks its depth against).

use crate::{CfarDepth, CfarKind, CfarParams, Grid, depth_image, fill_rows};
use gradeflow_core::prelude::*;
use gradeflow_radar::FmcwConfig;
use num_complex::Complex32;

/// The node's params.
#[derive(Params)]
pub struct CfarDepthParams {
    /// caso (smallest-of) or ca (cell-averaging)
    #[param(default = "caso", one_of = ["caso", "ca"])]
    pub cfar: String,
    /// training cells per side: [range, doppler]
    #[param(min = 0.0, default = pair(CfarParams::default().train))]
    pub train: [usize; 2],
    /// guard cells per side: [range, doppler]
    #[param(min = 0.0, default = pair(CfarParams::default().guard))]
    pub guard: [usize; 2],
    /// power over noise: [range, doppler]
    #[param(above = 0.0, default = pair(CfarParams::default().threshold).map(f64::from))]
    pub threshold: [f32; 2],
    /// depth image width in pixels (the camera's)
    #[param(min = 1.0, default = 256)]
    pub width: usize,
    /// depth image height in pixels (the camera's)
    #[param(min = 1.0, default = 128)]
    pub height: usize,
    /// the camera's horizontal field of view
    #[param(above = 0.0, below = 180.0, default = 90.0)]
    pub hfov_deg: f32,
    /// pixels each point covers around it
    #[param(min = 0.0, default = 2)]
    pub splat: usize,
    /// fill holes from the nearest point in the row
    #[param(default = true)]
    pub fill: bool,
}

fn pair<T>((a, b): (T, T)) -> [T; 2] {
    [a, b]
}

/// What the node accepts and produces: GRT indoor raw frames in, a depth image out.
pub fn contract() -> Contract {
    let raw: Vec<Dim> = FmcwConfig::grt_indoor()
        .frame_shape()
        .iter()
        .map(|&d| Dim::Fixed(d as u64))
        .collect();
    Contract::new(
        "gradeflow-cfar-depth",
        "CFAR point cloud projected into the camera's depth grid",
    )
    .params::<CfarDepthParams>()
    .input(PortContract::new("raw").dtype(DType::C32).shape(raw))
    .output(
        PortContract::new("depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
    .output(
        PortContract::new("detections")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())])
            .optional(),
    )
}

/// Turn every frame of `raw` into a depth image on `depth`, until `raw` ends.
pub fn run(ctx: &mut NodeContext) -> Result<()> {
    let radar = FmcwConfig::grt_indoor();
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
    let mut cfar =
        CfarDepth::new(radar, params).context(ErrorKind::Configuration, "cannot set up CFAR")?;
    let out = ctx.output("depth")?;
    let detections_out = ctx
        .spec()
        .outputs
        .contains_key("detections")
        .then(|| ctx.output("detections"))
        .transpose()?;
    let mut detections = vec![f32::NAN; h * w];
    let shape = [h as u64, w as u64];
    let mut inputs = ctx.inputs()?;
    while let Some(set) = inputs.recv()? {
        let frame = set.get("raw")?.as_slice::<Complex32>()?;
        let points = cfar.detect(frame).map_err(|e| Error::Port(e.to_string()))?;
        match &detections_out {
            None => out.publish_typed::<f32>(set.meta(), &shape, |dst| {
                depth_image(&points, &grid, splat, fill, dst)
            })?,
            Some(d) => {
                depth_image(&points, &grid, splat, false, &mut detections);
                d.publish_slice(set.meta(), &shape, &detections)?;
                out.publish_typed::<f32>(set.meta(), &shape, |dst| {
                    dst.copy_from_slice(&detections);
                    if fill {
                        fill_rows(dst, w);
                    }
                })?;
            }
        }
    }
    Ok(())
}
