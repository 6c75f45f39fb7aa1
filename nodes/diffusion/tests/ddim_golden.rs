//! The DDIM sampler against diffusers' `DDIMScheduler` (golden vectors written by
//! `tools/golden/ddim_golden.py`): timesteps for each spacing, and whole η = 0 sampling loops
//! for ε-, v- and sample-prediction with every beta schedule.

use gradeflow_diffusion::scheduler::{Ddim, SchedulerConfig};
use serde::Deserialize;

#[derive(Deserialize)]
struct Golden {
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct Case {
    config: serde_json::Value,
    steps: usize,
    timesteps: Vec<usize>,
    initial: Vec<f32>,
    trajectory: Vec<Vec<f32>>,
}

fn config(value: &serde_json::Value) -> SchedulerConfig {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scheduler_config.json");
    std::fs::write(&path, value.to_string()).unwrap();
    SchedulerConfig::from_file(&path).unwrap()
}

#[test]
fn sampling_matches_diffusers() {
    let golden: Golden =
        serde_json::from_str(include_str!("golden/ddim.json")).expect("golden file");
    assert_eq!(golden.cases.len(), 10);
    for case in &golden.cases {
        let ddim = Ddim::new(config(&case.config), case.steps).unwrap();
        assert_eq!(ddim.timesteps(), case.timesteps, "{}", case.config);
        let mut x = case.initial.clone();
        for (&t, expected) in ddim.timesteps().iter().zip(&case.trajectory) {
            // The fixed "model" the golden script used.
            let out: Vec<f32> = x.iter().map(|v| 0.8 * v - 0.1 + 1e-4 * t as f32).collect();
            ddim.step(&out, t, &mut x);
            for (a, b) in x.iter().zip(expected) {
                // diffusers computes in float32; we accumulate the schedule in float64.
                assert!(
                    (a - b).abs() <= 2e-5 * b.abs().max(1.0),
                    "{} t={t}: {a} vs {b}",
                    case.config
                );
            }
        }
    }
}

#[test]
fn bad_configs_are_refused_with_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scheduler_config.json");
    std::fs::write(&path, r#"{"prediction_type": "x0"}"#).unwrap();
    let err = SchedulerConfig::from_file(&path).unwrap_err().to_string();
    assert!(
        err.contains("scheduler_config.json") && err.contains("prediction_type"),
        "{err}"
    );
    std::fs::write(&path, r#"{"thresholding": true}"#).unwrap();
    let err = SchedulerConfig::from_file(&path).unwrap_err().to_string();
    assert!(err.contains("thresholding"), "{err}");
    let ok = SchedulerConfig::default();
    assert!(Ddim::new(ok.clone(), 0).is_err());
    assert!(Ddim::new(ok, 1001).is_err());
}
