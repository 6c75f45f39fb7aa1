//! The `gradeflow-diffusion` node: its [`contract`], its validation hook [`validate`] (what
//! `gradeflow check` asks and the start runs) and its body [`run`], which refines each
//! radar depth frame with [`DepthDiffusion::refine`](crate::DepthDiffusion::refine),
//! guided by the RGB branch's residuals when they arrived.

use crate::scheduler::SchedulerError;
use crate::{CheckedModels, DiffusionError, ModelFiles};
use gradeflow_core::prelude::*;
use gradeflow_onnx::{Backend, BackendParams};
use std::path::PathBuf;

/// The node's params.
#[derive(Params)]
pub struct DiffusionParams {
    /// directory with vae_encoder/vae_decoder/unet.onnx, scheduler_config.json,
    /// depth_normalization.json
    #[param(path, default = "models/grade-sim")]
    pub models: PathBuf,
    /// DDIM steps; 0: no U-Net, the radar depth encoded and decoded only (D(E(radar_depth)),
    /// the `decoded_radar` control), which takes no guidance
    #[param(min = 0.0, default = 8)]
    pub steps: usize,
    /// noise seed; each frame draws from (seed, frame id)
    #[param(min = 0.0, default = 0)]
    pub seed: u64,
    /// The runtime the models run on (`backend`, …).
    #[param(flatten)]
    pub runtime: BackendParams,
}

/// What the node accepts and produces.
pub fn contract() -> Contract {
    Contract::new(
        "gradeflow-diffusion",
        "radar-conditioned latent diffusion (DDIM) refining metric depth",
    )
    .params::<DiffusionParams>()
    .input(
        PortContract::new("radar_depth")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())]),
    )
    .input(
        PortContract::new("guidance")
            .dtype(DType::F32)
            .shape(vec![Dim::Symbol("K".into())])
            .optional(),
    )
    .output(PortContract::new("depth").same_as("radar_depth"))
}

/// The model directory read and checked, with the steps and seed it runs with and the
/// backend it runs on.
pub struct Validated {
    models: CheckedModels,
    steps: usize,
    seed: u64,
    backend: Backend,
}

/// Read the model directory and check it against the contract and the graph's ports. The
/// U-Net's guidance inputs are declared as the parts of `guidance`, so the RGB branch must
/// pack the same names and shapes in the same order.
pub fn validate(entry: &NodeEntry) -> Result<Validated, Refusal> {
    let DiffusionParams {
        models: dir,
        steps,
        seed,
        runtime,
    } = entry.params()?;
    let models = CheckedModels::read(&ModelFiles::in_dir(&dir), steps).map_err(|e| match e {
        DiffusionError::Scheduler(SchedulerError::Steps { .. }) => {
            Refusal::param("steps", e.to_string())
        }
        e => Refusal::param("models", e.to_string()),
    })?;
    let [h, w] = models.depth_shape();
    entry.expect_input_shape("radar_depth", &[h, w])?;
    if steps == 0 && entry.upstream("guidance").is_some() {
        return Err(Refusal::param(
            "steps",
            "0 steps decode the radar latent without the U-Net, so `guidance` would be ignored: disconnect it or give steps ≥ 1",
        ));
    }
    if entry.upstream("guidance").is_some() {
        entry.expect_input_shape("guidance", &[models.guidance_len()])?;
        entry.unpacks_input(
            "guidance",
            models.guidance_inputs().map(Part::from).collect(),
        );
    }
    Ok(Validated {
        models,
        steps,
        seed,
        backend: runtime.resolve()?,
    })
}

/// The noise seed of frame `frame_id`: every frame draws its own noise from the `seed`
/// param and its id, so a frame refines the same in every run.
pub fn frame_seed(seed: u64, frame_id: u64) -> u64 {
    seed ^ frame_id.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Optimise the checked models, then refine every radar depth frame until `radar_depth`
/// ends. A frame whose guidance never arrived (align policy `partial`) is refined radar
/// only and published flagged `DEGRADED`.
pub fn run(ctx: &mut NodeContext, validated: Validated) -> Result<()> {
    let Validated {
        models,
        steps,
        seed,
        backend,
    } = validated;
    let mut diffusion = models
        .into_runnable(&backend)
        .context(ErrorKind::Model, "cannot optimise the diffusion models")?;
    let [h, w] = diffusion.depth_shape();
    let guided = ctx.upstream("guidance").is_some();
    tracing::info!(
        "{} DDIM steps at timesteps {:?} (0: D(E(radar_depth)), no U-Net); {}",
        steps,
        diffusion.timesteps(),
        if guided { "RGB-guided" } else { "radar only" }
    );
    let out = ctx.output("depth")?;
    let mut inputs = ctx.inputs()?;
    let mut refined = vec![0.0f32; h * w];
    while let Some(set) = inputs.recv()? {
        let radar = set.get("radar_depth")?;
        // A camera frame that never arrived (align policy `partial`) means radar-only
        // diffusion for this frame, the path the guidance branch is trained to fall back to.
        let guidance = match set.try_get("guidance") {
            Some(g) => Some(g.as_slice::<f32>()?),
            None => None,
        };
        diffusion
            .refine(
                radar.as_slice::<f32>()?,
                guidance,
                frame_seed(seed, set.frame_id()),
                &mut refined,
            )
            .context(ErrorKind::Model, "refinement failed")?;
        let mut meta = set.meta();
        if guided && guidance.is_none() {
            meta.flags |= flags::DEGRADED;
        }
        out.publish_slice(meta, radar.shape(), &refined)?;
    }
    Ok(())
}
