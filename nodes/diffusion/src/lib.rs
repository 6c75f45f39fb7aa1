//! GRADE Stage 2 (§3.3 of the paper): the radar depth is encoded once into a conditioning
//! latent z_c; from seeded Gaussian noise, a U-Net sees [z_t, z_c] (8 channels) and the
//! timestep at every DDIM step, with the RGB guidance residuals added to its mid and
//! decoder blocks; the final latent is decoded to metric depth. K samples of a frame (each
//! from its own noise) run through one batched U-Net call per step, or one call each where
//! the backend batches poorly ([`UnetCalls`]), and their per-pixel spread is the node's
//! uncertainty ([`spread`]); with Stage 1 and the CFAR detections it gives the pixels to
//! trust ([`consistency`]).
//!
//! The models and their tensors are specified in `docs/models.md`. The node that runs them
//! is the [`node`] module ([`contract`], [`validate`], [`run`]); `main` only hands those to
//! `run_node_validated`, and `tests/in_process.rs` runs them in process through
//! `gradeflow_core::testing`.

#![warn(missing_docs)]

pub mod consistency;
pub mod node;
pub mod scheduler;
pub mod spread;

pub use node::{contract, run, validate};

use gradeflow_onnx::{Backend, Model, ModelFile, OnnxError, TensorSpec};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use scheduler::{Ddim, SchedulerConfig, SchedulerError};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Why the models cannot be read or a refinement failed.
#[derive(Debug, thiserror::Error)]
pub enum DiffusionError {
    /// A model file is unreadable, breaks the contract, or failed to run.
    #[error(transparent)]
    Model(#[from] OnnxError),
    /// `scheduler_config.json` is invalid, or the steps do not fit it.
    #[error(transparent)]
    Scheduler(#[from] SchedulerError),
    /// A JSON file next to the models (`depth_normalization.json`) is unreadable or invalid.
    #[error("{path}: {message}")]
    Sidecar {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The tensors given to a refinement do not have the models' sizes.
    #[error("{0}")]
    Input(String),
    /// The samples per frame cannot be drawn with these models and steps.
    #[error("{0}")]
    Samples(String),
}

/// Metres ↔ the autoencoder's [-1, 1] range (`depth_normalization.json`).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthNormalization {
    /// The depth that maps to -1.
    pub min_m: f32,
    /// The depth that maps to 1.
    pub max_m: f32,
}

impl DepthNormalization {
    /// Read and check `depth_normalization.json`.
    pub fn from_file(path: &Path) -> Result<Self, DiffusionError> {
        let fail = |message: String| DiffusionError::Sidecar {
            path: path.to_path_buf(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let n: DepthNormalization = serde_json::from_str(&text).map_err(|e| fail(e.to_string()))?;
        if !(n.min_m.is_finite() && n.max_m.is_finite() && n.max_m > n.min_m) {
            return Err(fail(format!(
                "min_m {} and max_m {} must be finite with max_m > min_m",
                n.min_m, n.max_m
            )));
        }
        Ok(n)
    }

    /// Metres to [-1, 1]; depths outside the range (and NaN: no return) clip to it.
    pub fn normalize(&self, metres: f32) -> f32 {
        let m = if metres.is_nan() { self.max_m } else { metres };
        let m = m.clamp(self.min_m, self.max_m);
        2.0 * (m - self.min_m) / (self.max_m - self.min_m) - 1.0
    }

    /// [-1, 1] to metres; values outside clip to the range.
    pub fn denormalize(&self, x: f32) -> f32 {
        self.min_m + (x.clamp(-1.0, 1.0) + 1.0) * 0.5 * (self.max_m - self.min_m)
    }
}

/// Where the diffusion node's files are; [`ModelFiles::in_dir`] gives the contract's names.
#[derive(Debug, Clone)]
pub struct ModelFiles {
    /// The autoencoder's encoder: `depth` [1, 1, H, W] in [-1, 1] → `latent`.
    pub vae_encoder: PathBuf,
    /// The autoencoder's decoder: `latent` → `depth` [1, 1, H, W] in [-1, 1].
    pub vae_decoder: PathBuf,
    /// The denoiser: `sample` [z_t, z_c], `timestep` and `guidance_*` → `model_output`.
    pub unet: PathBuf,
    /// diffusers' `DDIMScheduler` config the U-Net was trained with.
    pub scheduler_config: PathBuf,
    /// Metres ↔ the autoencoder's range ([`DepthNormalization`]).
    pub depth_normalization: PathBuf,
}

impl ModelFiles {
    /// The files of a model directory, by the contract's names.
    pub fn in_dir(dir: &Path) -> Self {
        ModelFiles {
            vae_encoder: dir.join("vae_encoder.onnx"),
            vae_decoder: dir.join("vae_decoder.onnx"),
            unet: dir.join("unet.onnx"),
            scheduler_config: dir.join("scheduler_config.json"),
            depth_normalization: dir.join("depth_normalization.json"),
        }
    }

    /// The same files with the autoencoder distilled from the frozen one,
    /// `vae_encoder_fast.onnx` and `vae_decoder_fast.onnx`
    /// (`tools/train/train_distill_autoencoder.py`): its latent space at less than half the
    /// cost, which the U-Net and its students run on unchanged. There is no falling back to
    /// the frozen files: a directory without them is refused when they are read.
    pub fn with_fast_autoencoder(mut self) -> Self {
        self.vae_encoder = self.vae_encoder.with_file_name("vae_encoder_fast.onnx");
        self.vae_decoder = self.vae_decoder.with_file_name("vae_decoder_fast.onnx");
        self
    }

    /// The same files with the U-Net distilled for `steps` DDIM steps,
    /// `unet_<steps>step.onnx`, where the directory has one (`tools/train/train_distill.py`);
    /// the U-Net the scheduler was trained with, `unet.onnx`, otherwise.
    pub fn for_steps(mut self, steps: usize) -> Self {
        let student = self.unet.with_file_name(format!("unet_{steps}step.onnx"));
        if student.is_file() {
            self.unet = student;
        }
        self
    }
}

/// Time spent per part of one refinement.
#[derive(Debug, Clone, Copy, Default)]
pub struct Timing {
    /// Encoding the radar depth into the conditioning latent.
    pub encode: Duration,
    /// Every DDIM step of the U-Net.
    pub denoise: Duration,
    /// Decoding the final latent into depth.
    pub decode: Duration,
}

/// How a frame's K samples go through the U-Net at each step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnetCalls {
    /// One call on a batch of K.
    Batched,
    /// One call per sample, on a batch of 1.
    PerSample,
}

impl UnetCalls {
    /// The cheaper way on `backend`: one call per sample on tract, whose batched
    /// convolutions cost about twice as much per sample as its single-image ones (its
    /// lazy im2col serves batch 1 only; docs/distillation.md), one batched call on
    /// onnxruntime.
    pub fn suited_to(backend: &Backend) -> UnetCalls {
        match backend {
            Backend::Tract => UnetCalls::PerSample,
            Backend::OnnxRuntime(_) => UnetCalls::Batched,
        }
    }
}

/// The diffusion node's models with what was read from them: `M` is [`ModelFile`] once the
/// files are read and checked ([`CheckedModels::read`], what `gradeflow check` asks), and
/// [`Model`] once they are optimised to run ([`DepthDiffusion`]).
pub struct Diffusion<M> {
    encoder: M,
    decoder: M,
    /// The U-Net (typed at batch `per_call`) and its sampler; `None` for 0 steps, which
    /// decodes z_c as it is (D(E(radar_depth)), the `decoded_radar` control that isolates the
    /// autoencoder).
    denoiser: Option<(M, Ddim)>,
    /// Samples drawn per frame, each from its own noise.
    samples: usize,
    /// Samples per U-Net call: `samples` or 1 ([`UnetCalls`]).
    per_call: usize,
    normalization: DepthNormalization,
    depth: [usize; 2],
    latent_len: usize,
    sample_index: usize,
    timestep_index: usize,
    /// The U-Net's guidance inputs, in its input order, with their input indices.
    guidance: Vec<(usize, TensorSpec)>,
    /// What the U-Net gets without guidance: zero residuals, made once.
    zero_guidance: Vec<Vec<f32>>,
}

/// The models read and checked, not yet optimised.
pub type CheckedModels = Diffusion<ModelFile>;
/// The models ready to refine depth.
pub type DepthDiffusion = Diffusion<Model>;

impl CheckedModels {
    /// Read the files and check the models against each other and the contract, without
    /// optimising them. `steps = 0` reads only the autoencoder: the U-Net and the scheduler
    /// are not needed to decode z_c. `samples` > 1 run in one call per step (`calls`
    /// [`UnetCalls::Batched`]) need a U-Net exported with a symbolic batch on `sample`,
    /// `timestep` and `model_output` (guidance stays batch 1 and broadcasts).
    pub fn read(
        files: &ModelFiles,
        steps: usize,
        samples: usize,
        calls: UnetCalls,
    ) -> Result<Self, DiffusionError> {
        if samples == 0 || (steps == 0 && samples > 1) {
            return Err(DiffusionError::Samples(format!(
                "{samples} samples with {steps} steps: draw at least 1, and 0 steps draw no \
                 noise, so their samples would all be the same"
            )));
        }
        let normalization = DepthNormalization::from_file(&files.depth_normalization)?;
        let encoder = ModelFile::read(&files.vae_encoder)?;
        let decoder = ModelFile::read(&files.vae_decoder)?;

        let input = encoder.expect_input("depth", &[Some(1), Some(1), None, None])?;
        let depth = [input.shape[2], input.shape[3]];
        let latent = encoder
            .expect_output("latent", &[Some(1), None, None, None])?
            .clone();
        let exact = |s: &[usize]| s.iter().map(|&d| Some(d)).collect::<Vec<_>>();
        decoder.expect_input("latent", &exact(&latent.shape))?;
        decoder.expect_output("depth", &exact(&input.shape))?;
        let mut models = Diffusion {
            encoder,
            decoder,
            denoiser: None,
            samples,
            per_call: match calls {
                UnetCalls::Batched => samples,
                UnetCalls::PerSample => 1,
            },
            normalization,
            depth,
            latent_len: latent.len(),
            sample_index: 0,
            timestep_index: 0,
            guidance: Vec::new(),
            zero_guidance: Vec::new(),
        };
        if steps == 0 {
            return Ok(models);
        }
        let ddim = Ddim::new(SchedulerConfig::from_file(&files.scheduler_config)?, steps)?;
        let batch = models.per_call;
        let unet = ModelFile::read_at_batch(&files.unet, batch)?;
        let (c, h, w) = (latent.shape[1], latent.shape[2], latent.shape[3]);
        let batch_hint = |e: OnnxError| match batch {
            1 => e,
            _ => unet.error(format!(
                "{}; {batch} samples in one call need its batch axis symbolic \
                 (tools/train/export.py BATCHED)",
                e.message
            )),
        };
        unet.expect_input("sample", &[Some(batch), Some(2 * c), Some(h), Some(w)])
            .map_err(batch_hint)?;
        unet.expect_input("timestep", &[Some(batch)])
            .map_err(batch_hint)?;
        unet.expect_output("model_output", &[Some(batch), Some(c), Some(h), Some(w)])
            .map_err(batch_hint)?;
        let index = |name: &str| unet.inputs().iter().position(|s| s.name == name).unwrap();
        let mut guidance = Vec::new();
        for (i, spec) in unet.inputs().iter().enumerate() {
            match spec.name.as_str() {
                "sample" | "timestep" => {}
                n if n.starts_with("guidance_") && spec.shape.first() == Some(&1) => {
                    guidance.push((i, spec.clone()))
                }
                n if n.starts_with("guidance_") => {
                    return Err(unet
                        .error(format!(
                            "input {spec} must have batch 1: one frame's guidance serves all its samples"
                        ))
                        .into());
                }
                n => {
                    return Err(unet
                        .error(format!(
                            "input `{n}` is not in the contract (sample, timestep, guidance_*)"
                        ))
                        .into());
                }
            }
        }
        models.zero_guidance = guidance.iter().map(|(_, s)| vec![0.0; s.len()]).collect();
        models.sample_index = index("sample");
        models.timestep_index = index("timestep");
        models.guidance = guidance;
        models.denoiser = Some((unet, ddim));
        Ok(models)
    }

    /// Make the models runnable on `backend`.
    pub fn into_runnable(self, backend: &Backend) -> Result<DepthDiffusion, DiffusionError> {
        Ok(Diffusion {
            encoder: self.encoder.into_model(backend)?,
            decoder: self.decoder.into_model(backend)?,
            denoiser: match self.denoiser {
                Some((unet, ddim)) => Some((unet.into_model(backend)?, ddim)),
                None => None,
            },
            samples: self.samples,
            per_call: self.per_call,
            normalization: self.normalization,
            depth: self.depth,
            latent_len: self.latent_len,
            sample_index: self.sample_index,
            timestep_index: self.timestep_index,
            guidance: self.guidance,
            zero_guidance: self.zero_guidance,
        })
    }
}

impl<M> Diffusion<M> {
    /// `[H, W]` of the depth images in and out.
    pub fn depth_shape(&self) -> [usize; 2] {
        self.depth
    }

    /// Samples drawn per frame.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The guidance tensors the U-Net takes, in the order they are packed.
    pub fn guidance_inputs(&self) -> impl Iterator<Item = &TensorSpec> {
        self.guidance.iter().map(|(_, s)| s)
    }

    /// Values of one packed guidance tensor (see `docs/models.md`).
    pub fn guidance_len(&self) -> usize {
        self.guidance.iter().map(|(_, s)| s.len()).sum()
    }

    /// The DDIM timesteps a refinement evaluates the U-Net at, from the noisiest; none for
    /// 0 steps.
    pub fn timesteps(&self) -> &[usize] {
        self.denoiser
            .as_ref()
            .map_or(&[], |(_, ddim)| ddim.timesteps())
    }
}

impl DepthDiffusion {
    /// Read the models, check them against each other and the contract, and make them
    /// runnable on `backend`, calling the U-Net as suits it ([`UnetCalls::suited_to`]).
    pub fn load(
        files: &ModelFiles,
        steps: usize,
        samples: usize,
        backend: &Backend,
    ) -> Result<Self, DiffusionError> {
        CheckedModels::read(files, steps, samples, UnetCalls::suited_to(backend))?
            .into_runnable(backend)
    }

    /// Refine `radar_depth` (metres, `[H, W]`) into `out`: the [`samples`](Self::samples)
    /// draws one after another, each `[H, W]` metres. `guidance` is the packed residuals of
    /// the RGB branch; `None` runs radar-only diffusion (zero residuals). Sample k starts
    /// from the noise of [`sample_seed`]`(seed, k)`, so the result depends only on the
    /// inputs and `seed`, and sample 0 is what a single-sample refinement gives. With 0
    /// steps the conditioning latent is decoded as it is, and guidance is refused: nothing
    /// would use it.
    pub fn refine(
        &mut self,
        radar_depth: &[f32],
        guidance: Option<&[f32]>,
        seed: u64,
        out: &mut [f32],
    ) -> Result<Timing, DiffusionError> {
        let pixels = self.depth[0] * self.depth[1];
        let k = self.samples;
        if radar_depth.len() != pixels || out.len() != k * pixels {
            return Err(DiffusionError::Input(format!(
                "depth images must have {pixels} values ({:?}), got {} in and {} out for {k} samples",
                self.depth,
                radar_depth.len(),
                out.len()
            )));
        }
        if guidance.is_some() && self.denoiser.is_none() {
            return Err(DiffusionError::Input(
                "guidance given to 0 steps, which decode the radar latent without the U-Net".into(),
            ));
        }
        if let Some(g) = guidance
            && g.len() != self.guidance_len()
        {
            return Err(DiffusionError::Input(format!(
                "guidance has {} values; the U-Net takes {}",
                g.len(),
                self.guidance_len()
            )));
        }
        let mut timing = Timing::default();
        let start = Instant::now();
        let normalized: Vec<f32> = radar_depth
            .iter()
            .map(|&d| self.normalization.normalize(d))
            .collect();
        let cond = self.encoder.run(&[&normalized])?.swap_remove(0);
        timing.encode = start.elapsed();
        let Some((unet, ddim)) = self.denoiser.as_mut() else {
            let start = Instant::now();
            self.decode_into(&cond, out)?;
            timing.decode = start.elapsed();
            return Ok(timing);
        };

        let start = Instant::now();
        let l = self.latent_len;
        let mut latents: Vec<f32> = (0..k)
            .flat_map(|i| {
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(sample_seed(seed, i));
                (0..l).map(move |_| -> f32 { StandardNormal.sample(&mut rng) })
            })
            .collect();
        let mut parts: Vec<&[f32]> = Vec::with_capacity(self.guidance.len());
        let mut offset = 0;
        for ((_, spec), zero) in self.guidance.iter().zip(&self.zero_guidance) {
            parts.push(match guidance {
                Some(g) => &g[offset..offset + spec.len()],
                None => zero,
            });
            offset += spec.len();
        }
        // [K, 2C, h, w]: each sample's [z_t, z_c].
        let mut sample = vec![0.0f32; 2 * l * k];
        for pair in sample.chunks_exact_mut(2 * l) {
            pair[l..].copy_from_slice(&cond);
        }
        let b = self.per_call;
        for &t in ddim.timesteps() {
            for (pair, z_t) in sample.chunks_exact_mut(2 * l).zip(latents.chunks_exact(l)) {
                pair[..l].copy_from_slice(z_t);
            }
            let timestep = vec![t as f32; b];
            for (call, z_ts) in sample
                .chunks_exact(2 * l * b)
                .zip(latents.chunks_exact_mut(l * b))
            {
                let mut feed: Vec<&[f32]> = vec![&[]; unet.inputs().len()];
                feed[self.sample_index] = call;
                feed[self.timestep_index] = &timestep;
                for ((i, _), part) in self.guidance.iter().zip(&parts) {
                    feed[*i] = part;
                }
                let model_output = unet.run(&feed)?.swap_remove(0);
                for (v, z_t) in model_output.chunks_exact(l).zip(z_ts.chunks_exact_mut(l)) {
                    ddim.step(v, t, z_t);
                }
            }
        }
        timing.denoise = start.elapsed();

        let start = Instant::now();
        for (z_0, depth) in latents.chunks_exact(l).zip(out.chunks_exact_mut(pixels)) {
            self.decode_into(z_0, depth)?;
        }
        timing.decode = start.elapsed();
        Ok(timing)
    }

    /// Decode `latent` into `out` (metres).
    fn decode_into(&mut self, latent: &[f32], out: &mut [f32]) -> Result<(), DiffusionError> {
        let decoded = self.decoder.run(&[latent])?.swap_remove(0);
        for (o, d) in out.iter_mut().zip(&decoded) {
            *o = self.normalization.denormalize(*d);
        }
        Ok(())
    }
}

/// The noise seed of sample `k` of a frame whose seed is `frame_seed`: sample 0 draws from the
/// frame seed itself, so one sample per frame refines as it always has.
pub fn sample_seed(frame_seed: u64, k: usize) -> u64 {
    frame_seed ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}
