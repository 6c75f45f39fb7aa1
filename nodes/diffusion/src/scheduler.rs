//! DDIM sampling (Song et al., 2021) with η = 0, configured by a diffusers
//! `scheduler_config.json` so a model trained with diffusers' schedules runs unchanged: the
//! same betas, the same timestep spacing, the same update (checked against diffusers'
//! `DDIMScheduler` on golden vectors in `tests/golden/ddim.json`).

use serde::Deserialize;
use std::path::Path;

/// Why a scheduler config cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SchedulerError {
    /// The config file is unreadable, malformed, or asks for what is not supported.
    #[error("{path}: {message}")]
    Config {
        /// The file.
        path: String,
        /// What is wrong with it, with the key.
        message: String,
    },
    /// The config's values do not make a schedule.
    #[error("{0}")]
    Invalid(String),
    /// The node's `steps` param does not fit the scheduler's training timesteps.
    #[error("steps = {steps}: must be 1 … num_train_timesteps ({max})")]
    Steps {
        /// The steps asked for.
        steps: usize,
        /// The scheduler's training timesteps.
        max: usize,
    },
}

/// How the betas run over the training timesteps (diffusers' `beta_schedule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaSchedule {
    /// Evenly from `beta_start` to `beta_end`.
    Linear,
    /// Evenly in √β, squared (Stable Diffusion's).
    ScaledLinear,
    /// The cosine schedule of Nichol & Dhariwal (2021), capped at 0.999.
    #[serde(rename = "squaredcos_cap_v2")]
    SquaredCosCapV2,
}

/// What the model predicts (diffusers' `prediction_type`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The noise ε.
    Epsilon,
    /// The velocity v = √ᾱ·ε − √(1−ᾱ)·x₀.
    VPrediction,
    /// The clean sample x₀.
    Sample,
}

/// Where the inference timesteps fall (diffusers' `timestep_spacing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Spacing {
    /// Multiples of T / steps from 0, plus `steps_offset`.
    Leading,
    /// Counted back from T by T / steps.
    Trailing,
    /// Evenly from 0 to T − 1, rounded.
    Linspace,
}

/// The keys of diffusers' `DDIMScheduler` config that change sampling; defaults are
/// diffusers' own. Unknown keys (`_class_name`, `_diffusers_version`, …) are ignored.
#[derive(Debug, Clone, Deserialize)]
#[serde(default)]
pub struct SchedulerConfig {
    /// T, the timesteps the model was trained on.
    pub num_train_timesteps: usize,
    /// The first beta of a linear or scaled-linear schedule.
    pub beta_start: f64,
    /// The last beta of a linear or scaled-linear schedule.
    pub beta_end: f64,
    /// How the betas run from `beta_start` to `beta_end`.
    pub beta_schedule: BetaSchedule,
    /// What the model predicts.
    pub prediction_type: Prediction,
    /// Where the inference timesteps fall.
    pub timestep_spacing: Spacing,
    /// Added to every `leading` timestep.
    pub steps_offset: usize,
    /// The last step goes to ᾱ = 1 (else to ᾱ of timestep 0).
    pub set_alpha_to_one: bool,
    /// Clip the predicted x₀ to ±`clip_sample_range`.
    pub clip_sample: bool,
    /// The bound of `clip_sample`.
    pub clip_sample_range: f64,
    /// Rescale the betas to zero terminal SNR (Lin et al. 2024).
    pub rescale_betas_zero_snr: bool,
    /// Dynamic thresholding; refused (pixel-space models only).
    pub thresholding: bool,
    /// Betas given one per training timestep, instead of a schedule.
    pub trained_betas: Option<Vec<f64>>,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        SchedulerConfig {
            num_train_timesteps: 1000,
            beta_start: 0.0001,
            beta_end: 0.02,
            beta_schedule: BetaSchedule::Linear,
            prediction_type: Prediction::Epsilon,
            timestep_spacing: Spacing::Leading,
            steps_offset: 0,
            set_alpha_to_one: true,
            clip_sample: true,
            clip_sample_range: 1.0,
            rescale_betas_zero_snr: false,
            thresholding: false,
            trained_betas: None,
        }
    }
}

impl SchedulerConfig {
    /// Read and check a diffusers `scheduler_config.json`; errors name the key.
    pub fn from_file(path: &Path) -> Result<Self, SchedulerError> {
        let fail = |message: String| SchedulerError::Config {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let config: SchedulerConfig = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| fail(format!("`{}`: {}", e.path(), e.inner())))?;
        if config.thresholding {
            return Err(fail(
                "`thresholding`: dynamic thresholding is for pixel-space models and is not supported".into(),
            ));
        }
        if config.num_train_timesteps < 2 {
            return Err(fail("`num_train_timesteps` must be at least 2".into()));
        }
        Ok(config)
    }
}

/// A DDIM sampler for a fixed number of inference steps.
#[derive(Debug, Clone)]
pub struct Ddim {
    config: SchedulerConfig,
    alphas_cumprod: Vec<f64>,
    final_alpha_cumprod: f64,
    timesteps: Vec<usize>,
    step_ratio: usize,
}

impl Ddim {
    /// The sampler of `config` for `steps` inference steps (1 … T).
    pub fn new(config: SchedulerConfig, steps: usize) -> Result<Self, SchedulerError> {
        let t = config.num_train_timesteps;
        if steps == 0 || steps > t {
            return Err(SchedulerError::Steps { steps, max: t });
        }
        let mut betas = match (&config.trained_betas, config.beta_schedule) {
            (Some(b), _) if b.len() == t => b.clone(),
            (Some(b), _) => {
                return Err(SchedulerError::Invalid(format!(
                    "trained_betas has {} values, num_train_timesteps is {t}",
                    b.len()
                )));
            }
            (None, BetaSchedule::Linear) => linspace(config.beta_start, config.beta_end, t),
            (None, BetaSchedule::ScaledLinear) => {
                linspace(config.beta_start.sqrt(), config.beta_end.sqrt(), t)
                    .into_iter()
                    .map(|b| b * b)
                    .collect()
            }
            (None, BetaSchedule::SquaredCosCapV2) => {
                let alpha_bar = |x: f64| {
                    ((x + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                        .cos()
                        .powi(2)
                };
                (0..t)
                    .map(|i| {
                        let (t1, t2) = (i as f64 / t as f64, (i + 1) as f64 / t as f64);
                        (1.0 - alpha_bar(t2) / alpha_bar(t1)).min(0.999)
                    })
                    .collect()
            }
        };
        if config.rescale_betas_zero_snr {
            betas = rescale_zero_terminal_snr(&betas);
        }
        let mut alphas_cumprod = Vec::with_capacity(t);
        let mut acc = 1.0;
        for b in &betas {
            acc *= 1.0 - b;
            alphas_cumprod.push(acc);
        }
        let final_alpha_cumprod = if config.set_alpha_to_one {
            1.0
        } else {
            alphas_cumprod[0]
        };
        let step_ratio = t / steps;
        let timesteps: Vec<usize> = match config.timestep_spacing {
            Spacing::Linspace => linspace(0.0, (t - 1) as f64, steps)
                .into_iter()
                .rev()
                .map(|x| x.round_ties_even() as usize)
                .collect(),
            Spacing::Leading => (0..steps)
                .rev()
                .map(|i| i * step_ratio + config.steps_offset)
                .collect(),
            Spacing::Trailing => {
                let ratio = t as f64 / steps as f64;
                (0..steps)
                    .map(|i| (t as f64 - i as f64 * ratio).round_ties_even() as usize - 1)
                    .collect()
            }
        };
        if let Some(&bad) = timesteps.iter().find(|&&ts| ts >= t) {
            return Err(SchedulerError::Invalid(format!(
                "timestep {bad} (steps_offset {}) is past num_train_timesteps {t}",
                config.steps_offset
            )));
        }
        Ok(Ddim {
            config,
            alphas_cumprod,
            final_alpha_cumprod,
            timesteps,
            step_ratio,
        })
    }

    /// The timesteps to evaluate the model at, from the noisiest.
    pub fn timesteps(&self) -> &[usize] {
        &self.timesteps
    }

    /// The config it was made from.
    pub fn config(&self) -> &SchedulerConfig {
        &self.config
    }

    /// One DDIM update (η = 0): from the model's output at `timestep`, replace `sample` x_t
    /// with x_{t−Δ} in place.
    pub fn step(&self, model_output: &[f32], timestep: usize, sample: &mut [f32]) {
        assert_eq!(model_output.len(), sample.len());
        let a_t = self.alphas_cumprod[timestep];
        // diffusers steps back by T / steps whatever the spacing says.
        let a_prev = timestep
            .checked_sub(self.step_ratio)
            .map_or(self.final_alpha_cumprod, |p| self.alphas_cumprod[p]);
        let (sa, sb) = (a_t.sqrt(), (1.0 - a_t).sqrt());
        let (sa_prev, sb_prev) = (a_prev.sqrt(), (1.0 - a_prev).sqrt());
        let clip = self
            .config
            .clip_sample
            .then_some(self.config.clip_sample_range);
        for (x, &m) in sample.iter_mut().zip(model_output) {
            let (x_t, m) = (*x as f64, m as f64);
            let (mut x0, eps) = match self.config.prediction_type {
                Prediction::Epsilon => ((x_t - sb * m) / sa, m),
                Prediction::Sample => (m, (x_t - sa * m) / sb),
                Prediction::VPrediction => (sa * x_t - sb * m, sa * m + sb * x_t),
            };
            if let Some(r) = clip {
                x0 = x0.clamp(-r, r);
            }
            *x = (sa_prev * x0 + sb_prev * eps) as f32;
        }
    }
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![a];
    }
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// Lin et al. 2024 ("Common diffusion noise schedules are flawed"): shift the schedule so
/// the last timestep has zero SNR, as diffusers' `rescale_betas_zero_snr` does.
fn rescale_zero_terminal_snr(betas: &[f64]) -> Vec<f64> {
    let mut acc = 1.0;
    let mut sqrt_bar: Vec<f64> = betas
        .iter()
        .map(|b| {
            acc *= 1.0 - b;
            acc.sqrt()
        })
        .collect();
    let (first, last) = (sqrt_bar[0], sqrt_bar[sqrt_bar.len() - 1]);
    for s in &mut sqrt_bar {
        *s = (*s - last) * first / (first - last);
    }
    let bar: Vec<f64> = sqrt_bar.iter().map(|s| s * s).collect();
    std::iter::once(bar[0])
        .chain(bar.windows(2).map(|w| w[1] / w[0]))
        .map(|a| 1.0 - a)
        .collect()
}
