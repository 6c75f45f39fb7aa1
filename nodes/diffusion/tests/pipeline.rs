//! The diffusion pipeline on the shipped models: deterministic per seed, radar-only when
//! no guidance is given, and refusing models that do not fit together.

mod common;

use common::{copy_of_models, models};
use gradeflow_diffusion::{DepthDiffusion, ModelFiles};
use gradeflow_onnx::Backend;

fn radar_depth(h: usize, w: usize) -> Vec<f32> {
    (0..h * w)
        .map(|i| 1.0 + 8.0 * ((i % w) as f32 / w as f32))
        .collect()
}

#[test]
fn refinement_is_deterministic_per_seed_and_zero_guidance_is_radar_only() {
    let mut d =
        DepthDiffusion::load(&ModelFiles::in_dir(&models()), 8, 1, &Backend::Tract).unwrap();
    assert_eq!(d.timesteps().len(), 8);
    let [h, w] = d.depth_shape();
    let radar = radar_depth(h, w);
    let mut a = vec![0.0; h * w];
    let mut b = vec![0.0; h * w];
    d.refine(&radar, None, 7, &mut a).unwrap();
    d.refine(&radar, None, 7, &mut b).unwrap();
    assert_eq!(a, b, "same inputs and seed, same depth");
    assert!(a.iter().all(|v| v.is_finite() && (0.0..=11.18).contains(v)));

    let zeros = vec![0.0; d.guidance_len()];
    d.refine(&radar, Some(&zeros), 7, &mut b).unwrap();
    assert_eq!(a, b, "no guidance is zero residuals");

    d.refine(&radar, None, 8, &mut b).unwrap();
    assert_ne!(a, b, "another seed draws other noise");

    let err = d
        .refine(&radar, Some(&zeros[1..]), 7, &mut b)
        .unwrap_err()
        .to_string();
    assert!(err.contains("guidance has"), "{err}");
}

#[test]
fn models_that_do_not_fit_together_are_refused_by_name() {
    let dir = copy_of_models();
    let mut files = ModelFiles::in_dir(dir.path());
    files.vae_encoder = dir.path().join("vae_decoder.onnx");
    let err = DepthDiffusion::load(&files, 8, 1, &Backend::Tract)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("vae_decoder.onnx") && err.contains("no input `depth`"),
        "{err}"
    );

    let files = ModelFiles::in_dir(dir.path());
    std::fs::write(&files.depth_normalization, r#"{"min_m": 5, "max_m": 1}"#).unwrap();
    let err = DepthDiffusion::load(&files, 8, 1, &Backend::Tract)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("depth_normalization.json") && err.contains("max_m"),
        "{err}"
    );
}
