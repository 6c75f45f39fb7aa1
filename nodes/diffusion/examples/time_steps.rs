//! What one refinement costs at each step count, in one process on one thread (tract): the
//! 8-step teacher, each distilled student (`unet_<N>step.onnx`) and the teacher undistilled at
//! the student's steps, the teacher and the 1-step student on the distilled autoencoder
//! (`vae_*_fast.onnx`, where the directory has it), and (one sample) 0 steps, the autoencoder
//! alone. Configurations alternate in rounds, so a change in the machine's load touches all
//! alike. Prints a Markdown table of median milliseconds per part (encode, DDIM steps,
//! decode) and each total's ratio to the teacher's.
//!
//! ```text
//! cargo build --release --workspace --example time_steps
//! target/release/examples/time_steps [models/grade-sim] [runs] [samples]
//! ```
//!
//! `samples` (default 1): draws per frame; above 1, each configuration runs them both through
//! one batched U-Net call per step and one call each (tract's default, `UnetCalls`).

use gradeflow_diffusion::{CheckedModels, DepthDiffusion, ModelFiles, Timing, UnetCalls};
use gradeflow_onnx::Backend;
use std::path::PathBuf;
use std::time::Duration;

/// Refinements per configuration per round.
const ROUND: usize = 5;
const TEACHER_STEPS: usize = 8;

struct Config {
    label: String,
    diffusion: DepthDiffusion,
    timings: Vec<Timing>,
}

fn median_ms(mut v: Vec<Duration>) -> f64 {
    v.sort();
    v[v.len() / 2].as_secs_f64() * 1e3
}

fn main() {
    let mut args = std::env::args().skip(1);
    let root = PathBuf::from(args.next().unwrap_or("models/grade-sim".into()));
    let runs: usize = args.next().map_or(100, |s| s.parse().expect("runs"));
    let samples: usize = args.next().map_or(1, |s| s.parse().expect("samples"));
    let calls: &[UnetCalls] = match samples {
        1 => &[UnetCalls::PerSample],
        _ => &[UnetCalls::PerSample, UnetCalls::Batched],
    };
    let load = |steps: usize, files: ModelFiles, calls: UnetCalls| -> DepthDiffusion {
        CheckedModels::read(&files, steps, samples, calls)
            .and_then(|m| m.into_runnable(&Backend::Tract))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let fast = ModelFiles::in_dir(&root).with_fast_autoencoder();
    let mut configs = vec![];
    for &call in calls {
        let how = match (samples, call) {
            (1, _) => "",
            (_, UnetCalls::PerSample) => ", one call each",
            (_, UnetCalls::Batched) => ", batched",
        };
        configs.push(Config {
            label: format!("{TEACHER_STEPS} steps, unet.onnx (teacher){how}"),
            diffusion: load(TEACHER_STEPS, ModelFiles::in_dir(&root), call),
            timings: Vec::new(),
        });
        for steps in [4, 2, 1] {
            let student = ModelFiles::in_dir(&root).for_steps(steps);
            if student.unet.file_name() != Some("unet.onnx".as_ref()) {
                configs.push(Config {
                    label: format!(
                        "{steps} step(s), {} (distilled){how}",
                        student.unet.file_name().unwrap().display()
                    ),
                    diffusion: load(steps, student, call),
                    timings: Vec::new(),
                });
            }
            configs.push(Config {
                label: format!("{steps} step(s), unet.onnx (undistilled){how}"),
                diffusion: load(steps, ModelFiles::in_dir(&root), call),
                timings: Vec::new(),
            });
        }
        if fast.vae_encoder.is_file() {
            for steps in [TEACHER_STEPS, 1] {
                let files = ModelFiles::in_dir(&root)
                    .for_steps(steps)
                    .with_fast_autoencoder();
                configs.push(Config {
                    label: format!(
                        "{steps} step(s), {}, fast autoencoder{how}",
                        files.unet.file_name().unwrap().display()
                    ),
                    diffusion: load(steps, files, call),
                    timings: Vec::new(),
                });
            }
        }
    }
    if samples == 1 {
        // 0 steps decode z_c as it is: one draw, there is nothing to sample.
        configs.push(Config {
            label: "0 steps (autoencoder only)".into(),
            diffusion: load(0, ModelFiles::in_dir(&root), UnetCalls::PerSample),
            timings: Vec::new(),
        });
        if fast.vae_encoder.is_file() {
            configs.push(Config {
                label: "0 steps (fast autoencoder only)".into(),
                diffusion: load(0, fast.clone(), UnetCalls::PerSample),
                timings: Vec::new(),
            });
        }
    }
    let [h, w] = configs[0].diffusion.depth_shape();
    // A wall receding from 1 m to 9 m: the cost does not depend on the content.
    let radar: Vec<f32> = (0..h * w)
        .map(|i| 1.0 + 8.0 * ((i % w) as f32 / w as f32))
        .collect();
    let mut out = vec![0.0f32; samples * h * w];
    let mut refine = |c: &mut Config, frame: u64| {
        c.diffusion
            .refine(&radar, None, frame, &mut out)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    for c in &mut configs {
        refine(c, 0); // warm-up
    }
    for round in 0..runs.div_ceil(ROUND) {
        for c in &mut configs {
            for i in 0..ROUND {
                let t = refine(c, (round * ROUND + i) as u64);
                c.timings.push(t);
            }
        }
    }
    println!(
        "one thread (tract), {samples} sample(s) per frame, {runs} refinements per configuration in rounds of {ROUND}, interleaved"
    );
    println!(
        "| configuration | encode (ms) | DDIM steps (ms) | decode (ms) | total (ms) | total / teacher | steps / teacher |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let part =
        |c: &Config, f: fn(&Timing) -> Duration| median_ms(c.timings.iter().map(f).collect());
    let total = |t: &Timing| t.encode + t.denoise + t.decode;
    let (teacher_total, teacher_steps) =
        (part(&configs[0], total), part(&configs[0], |t| t.denoise));
    for c in &configs {
        let steps = part(c, |t| t.denoise);
        println!(
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            c.label,
            part(c, |t| t.encode),
            steps,
            part(c, |t| t.decode),
            part(c, total),
            part(c, total) / teacher_total,
            steps / teacher_steps,
        );
    }
}
