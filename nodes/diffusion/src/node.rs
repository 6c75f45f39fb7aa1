//! The `gradeflow-diffusion` node: its [`contract`], its validation hook [`validate`] (what
//! `gradeflow check` asks and the start runs) and its body [`run`], which refines each
//! radar depth frame with [`DepthDiffusion::refine`](crate::DepthDiffusion::refine),
//! guided by the RGB branch's residuals when they arrived. A graph that declares the
//! `uncertainty`, `confidence`, `valid` or `masked_depth` outputs gets K samples per frame,
//! their spread ([`spread`](crate::spread)) and the radar-consistency mask
//! ([`consistency`](crate::consistency)).

use crate::consistency::{VALID, ValidityRule};
use crate::scheduler::SchedulerError;
use crate::spread::{confidence, summarize};
use crate::{CheckedModels, DiffusionError, ModelFiles, UnetCalls};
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
    /// DDIM steps, run by the directory's `unet_<steps>step.onnx` (a distilled student)
    /// where it has one and `distilled` is on, else by `unet.onnx`; 0: no U-Net, the radar
    /// depth encoded and decoded only (D(E(radar_depth)), the `decoded_radar` control), which
    /// takes no guidance
    #[param(min = 0.0, default = 8)]
    pub steps: usize,
    /// serve a distilled student for `steps` where one is shipped; off: the teacher
    /// `unet.onnx` at `steps`, the undistilled control a student must beat
    #[param(default = true)]
    pub distilled: bool,
    /// encode and decode with the autoencoder distilled from the frozen one
    /// (`vae_encoder_fast.onnx`, `vae_decoder_fast.onnx`): the same latent space at less than
    /// half the cost; off: the frozen autoencoder Stage 2 was trained on
    #[param(default = false)]
    pub fast_autoencoder: bool,
    /// noise seed; each frame draws from (seed, frame id), each of its samples from (that, k)
    #[param(min = 0.0, default = 0)]
    pub seed: u64,
    /// samples per frame; `depth` is their per-pixel median. Unset: 4 when `uncertainty` or
    /// `confidence` is declared, else 1
    #[param(min = 1.0)]
    pub samples: Option<usize>,
    /// the samples through one batched U-Net call per step (true) or one call each (false).
    /// Unset: one call each on tract, whose batched convolutions cost twice as much per
    /// sample, one batched call on onnxruntime. Outputs agree to float rounding either way
    pub batched: Option<bool>,
    /// the samples' standard deviation (metres) at which `confidence` = exp(−σ / scale) is 1/e
    #[param(above = 0.0, default = 0.25)]
    pub confidence_scale_m: f32,
    /// `valid`: the largest standard deviation of the samples (metres)
    #[param(above = 0.0, default = 0.5)]
    pub max_uncertainty_m: f32,
    /// `valid`: how far from Stage 1's depth (`radar_depth`) a pixel may move: [metres,
    /// fraction of that depth], the larger applies
    #[param(min = 0.0, default = [0.5, 0.15])]
    pub stage1_tolerance: [f32; 2],
    /// `valid`: how far beyond a CFAR detection covering it a pixel may lie (metres)
    #[param(min = 0.0, default = 0.3)]
    pub cfar_margin_m: f32,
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
    .input(
        PortContract::new("detections")
            .same_as("radar_depth")
            .optional(),
    )
    .output(PortContract::new("depth").same_as("radar_depth"))
    .output(
        PortContract::new("uncertainty")
            .same_as("radar_depth")
            .optional(),
    )
    .output(
        PortContract::new("confidence")
            .same_as("radar_depth")
            .optional(),
    )
    .output(
        PortContract::new("valid")
            .dtype(DType::U8)
            .shape(vec![Dim::Symbol("H".into()), Dim::Symbol("W".into())])
            .optional(),
    )
    .output(
        PortContract::new("masked_depth")
            .same_as("radar_depth")
            .optional(),
    )
}

/// The outputs that need the spread of several samples.
const SPREAD_OUTPUTS: [&str; 4] = ["uncertainty", "confidence", "valid", "masked_depth"];

/// The model directory read and checked, with the steps and seed it runs with and the
/// backend it runs on.
pub struct Validated {
    models: CheckedModels,
    /// the U-Net file that serves `steps` (a distilled student's, where the directory has one)
    unet: std::path::PathBuf,
    /// the encoder file (the frozen autoencoder's, or with `fast_autoencoder` the distilled one's)
    encoder: std::path::PathBuf,
    steps: usize,
    seed: u64,
    confidence_scale_m: f32,
    rule: ValidityRule,
    backend: Backend,
}

/// Read the model directory and check it against the contract and the graph's ports. The
/// U-Net's guidance inputs are declared as the parts of `guidance`, so the RGB branch must
/// pack the same names and shapes in the same order.
pub fn validate(entry: &NodeEntry) -> Result<Validated, Refusal> {
    let DiffusionParams {
        models: dir,
        steps,
        distilled,
        fast_autoencoder,
        seed,
        samples,
        batched,
        confidence_scale_m,
        max_uncertainty_m,
        stage1_tolerance,
        cfar_margin_m,
        runtime,
    } = entry.params()?;
    let backend = runtime.resolve()?;
    let calls = match batched {
        Some(true) => UnetCalls::Batched,
        Some(false) => UnetCalls::PerSample,
        None => UnetCalls::suited_to(&backend),
    };
    let spread = SPREAD_OUTPUTS
        .iter()
        .find(|o| entry.spec().outputs.contains_key(**o));
    let samples = samples.unwrap_or(if spread.is_some() { 4 } else { 1 });
    if let (Some(output), 1) = (spread, samples) {
        return Err(Refusal::param(
            "samples",
            format!("`{output}` is the spread of several samples: give samples ≥ 2, or drop it"),
        ));
    }
    let files = ModelFiles::in_dir(&dir);
    let files = if distilled {
        files.for_steps(steps)
    } else {
        files
    };
    let files = if fast_autoencoder {
        let fast = files.with_fast_autoencoder();
        if let Some(missing) = [&fast.vae_encoder, &fast.vae_decoder]
            .into_iter()
            .find(|f| !f.is_file())
        {
            return Err(Refusal::param(
                "fast_autoencoder",
                format!(
                    "{} does not exist: distil it with tools/train/run_fast_autoencoder.sh, or turn fast_autoencoder off",
                    missing.display()
                ),
            ));
        }
        fast
    } else {
        files
    };
    let models = CheckedModels::read(&files, steps, samples, calls).map_err(|e| match e {
        DiffusionError::Scheduler(SchedulerError::Steps { .. }) => {
            Refusal::param("steps", e.to_string())
        }
        DiffusionError::Samples(_) => Refusal::param("samples", e.to_string()),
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
        unet: files.unet,
        encoder: files.vae_encoder,
        steps,
        seed,
        confidence_scale_m,
        rule: ValidityRule {
            max_uncertainty_m,
            stage1_tolerance,
            cfar_margin_m,
        },
        backend,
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
        unet,
        encoder,
        steps,
        seed,
        confidence_scale_m,
        rule,
        backend,
    } = validated;
    let mut diffusion = models
        .into_runnable(&backend)
        .context(ErrorKind::Model, "cannot optimise the diffusion models")?;
    let [h, w] = diffusion.depth_shape();
    let guided = ctx.upstream("guidance").is_some();
    let k = diffusion.samples();
    tracing::info!(
        "{} DDIM steps at timesteps {:?} (0: D(E(radar_depth)), no U-Net) by {}, autoencoder {}; {} sample(s) per frame; {}",
        steps,
        diffusion.timesteps(),
        unet.display(),
        encoder.display(),
        k,
        if guided { "RGB-guided" } else { "radar only" }
    );
    let out = ctx.output("depth")?;
    let uncertainty_out = ctx.optional_output("uncertainty")?;
    let confidence_out = ctx.optional_output("confidence")?;
    let valid_out = ctx.optional_output("valid")?;
    let masked_out = ctx.optional_output("masked_depth")?;
    let mut valid = vec![0u8; h * w];
    let mut masked = vec![0.0f32; h * w];
    let mut inputs = ctx.inputs()?;
    let mut samples = vec![0.0f32; k * h * w];
    let (mut depth, mut std) = (vec![0.0f32; h * w], vec![0.0f32; h * w]);
    let mut confident = vec![0.0f32; h * w];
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
                &mut samples,
            )
            .context(ErrorKind::Model, "refinement failed")?;
        summarize(&samples, k, &mut depth, &mut std);
        let mut meta = set.meta();
        if guided && guidance.is_none() {
            meta.flags |= flags::DEGRADED;
        }
        out.publish_slice(meta, radar.shape(), &depth)?;
        if let Some(o) = &uncertainty_out {
            o.publish_slice(meta, radar.shape(), &std)?;
        }
        if let Some(o) = &confidence_out {
            for (c, s) in confident.iter_mut().zip(&std) {
                *c = confidence(*s, confidence_scale_m);
            }
            o.publish_slice(meta, radar.shape(), &confident)?;
        }
        if valid_out.is_some() || masked_out.is_some() {
            let detections = match set.try_get("detections") {
                Some(d) => Some(d.as_slice::<f32>()?),
                None => None,
            };
            rule.mask(
                &depth,
                &std,
                radar.as_slice::<f32>()?,
                detections,
                &mut valid,
            );
            if let Some(o) = &valid_out {
                o.publish_slice(meta, radar.shape(), &valid)?;
            }
            if let Some(o) = &masked_out {
                for ((m, d), v) in masked.iter_mut().zip(&depth).zip(&valid) {
                    *m = if *v == VALID { *d } else { f32::NAN };
                }
                o.publish_slice(meta, radar.shape(), &masked)?;
            }
        }
    }
    Ok(())
}
