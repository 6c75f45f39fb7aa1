//! `gradeflow-diffusion`: refines the radar depth with the radar-conditioned latent diffusion
//! of GRADE Stage 2, optionally guided by the RGB branch's residuals.

use gradeflow_core::prelude::*;
use gradeflow_diffusion::scheduler::SchedulerError;
use gradeflow_diffusion::{CheckedModels, DiffusionError, ModelFiles};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Params)]
struct DiffusionParams {
    /// directory with vae_encoder/vae_decoder/unet.onnx, scheduler_config.json,
    /// depth_normalization.json
    #[param(path, default = "models/grade-sim")]
    models: PathBuf,
    /// DDIM steps
    #[param(min = 1.0, default = 8)]
    steps: usize,
    /// noise seed; each frame draws from (seed, frame id)
    #[param(min = 0.0, default = 0)]
    seed: u64,
}

/// The model directory read and checked against the contract and the graph's ports, with
/// the steps and seed: what `gradeflow check` asks and the start runs. The U-Net's
/// guidance inputs are declared as the parts of `guidance`, so the RGB branch must pack the
/// same names and shapes in the same order.
fn read_models(entry: &NodeEntry) -> Result<(CheckedModels, usize, u64), Refusal> {
    let DiffusionParams {
        models: dir,
        steps,
        seed,
    } = entry.params()?;
    let checked = CheckedModels::read(&ModelFiles::in_dir(&dir), steps).map_err(|e| match e {
        DiffusionError::Scheduler(SchedulerError::Steps { .. }) => {
            Refusal::param("steps", e.to_string())
        }
        e => Refusal::param("models", e.to_string()),
    })?;
    let [h, w] = checked.depth_shape();
    entry.expect_input_shape("radar_depth", &[h, w])?;
    if entry.upstream("guidance").is_some() {
        entry.expect_input_shape("guidance", &[checked.guidance_len()])?;
        entry.unpacks_input(
            "guidance",
            checked.guidance_inputs().map(Part::from).collect(),
        );
    }
    Ok((checked, steps, seed))
}

fn main() -> ExitCode {
    let contract = Contract::new(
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
    .output(PortContract::new("depth").same_as("radar_depth"));
    run_node_validated(contract, read_models, |ctx, (checked, steps, seed)| {
        let mut diffusion = checked
            .into_runnable()
            .context(ErrorKind::Model, "cannot optimise the diffusion models")?;
        let [h, w] = diffusion.depth_shape();
        let guided = ctx.upstream("guidance").is_some();
        tracing::info!(
            "{} DDIM steps at timesteps {:?}; {}",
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
            let frame_seed = seed ^ set.frame_id().wrapping_mul(0x9E37_79B9_7F4A_7C15);
            diffusion
                .refine(radar.as_slice::<f32>()?, guidance, frame_seed, &mut refined)
                .context(ErrorKind::Model, "refinement failed")?;
            let mut meta = set.meta();
            if guided && guidance.is_none() {
                meta.flags |= flags::DEGRADED;
            }
            out.publish_slice(meta, radar.shape(), &refined)?;
        }
        Ok(())
    })
}
