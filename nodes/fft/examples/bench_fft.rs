//! Per-frame timing of the FFT node's work on the golden frames, for
//! `tools/bench/fft_vs_xwr.py`, which runs xwr's numpy RSP on the same frames beside it.
//!
//! ```text
//! cargo build --release --workspace --example bench_fft
//! target/release/examples/bench_fft [--case grt] [--iters 500]
//! ```
//!
//! `--case` names a case of `tests/golden/fft/golden.json` (its frames and xwr options). Five
//! stages are timed, each over `--iters` frames after a warm-up, cycling through the case's
//! frames: `spectrum` (complex frame → complex spectrum, what xwr computes),
//! `representation` (spectrum → magnitude/phase tensor on its own), `node` (frame → that
//! tensor in one pass: the node's whole per-frame work short of the IPC), `from_int16`
//! (the DCA1000 conversion first, as for a raw capture) and `fft_calls`: the range and
//! Doppler FFTs alone, planned as the processor plans them, with nothing around them (no
//! transpose, angle transform or store): the floor of `spectrum` for any implementation on
//! rustfft. The process is single-threaded; the script pins it to one CPU. Prints one JSON
//! object.

use gradeflow_fft::{Complex32, Processor, Representation, iq_from_iiqq, iq_from_iiqq_into};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

#[path = "../tests/common/golden_case.rs"]
mod golden_case;
use golden_case::config;

fn main() -> Result<(), String> {
    let mut case_name = "grt".to_string();
    let mut iters = 500usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--case" => case_name = value()?,
            "--iters" => iters = value()?.parse().map_err(|e| format!("--iters: {e}"))?,
            _ => return Err(format!("unknown argument {a:?} (--case NAME, --iters N)")),
        }
    }
    if iters == 0 {
        return Err("--iters must be positive".into());
    }
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden/fft");
    let meta: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("golden.json")).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let case = meta["cases"]
        .as_array()
        .and_then(|cs| cs.iter().find(|c| c["name"] == case_name.as_str()))
        .ok_or(format!("no case {case_name:?} in golden.json"))?;
    let file = case["frames"].as_str().ok_or("case without frames")?;
    let bytes = std::fs::read(dir.join(file)).map_err(|e| format!("{file}: {e}"))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| format!("{file}: {e}"))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let raw: Vec<i16> = npy.into_vec().map_err(|e| format!("{file}: {e}"))?;
    let [batch, chirps, _, _, words] = shape[..] else {
        return Err(format!(
            "{file}: shape {shape:?} is not [batch, chirps, 3, 4, 2N]"
        ));
    };
    let frames: Vec<&[i16]> = raw.chunks_exact(raw.len() / batch).collect();
    let iq: Vec<Vec<Complex32>> = frames
        .iter()
        .map(|f| iq_from_iiqq(f))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;

    let mut p = Processor::new(chirps, words / 2, &config(case)).map_err(|e| e.to_string())?;
    let repr = Representation::default();
    let mut spectrum_out = vec![Complex32::ZERO; p.output_len()];
    let mut out = vec![0f32; 2 * p.output_len()];
    let mut scratch_iq = vec![Complex32::ZERO; p.input_len()];

    let spectrum = time(iters, |i| {
        p.spectrum(&iq[i % batch], &mut spectrum_out)
            .map_err(|e| e.to_string())
    })?;
    let representation = time(iters, |_| {
        repr.write(&spectrum_out, &mut out)
            .map_err(|e| e.to_string())
    })?;
    let node = time(iters, |i| {
        p.represent(&iq[i % batch], &repr, &mut out)
            .map_err(|e| e.to_string())
    })?;
    let from_int16 = time(iters, |i| {
        iq_from_iiqq_into(frames[i % batch], &mut scratch_iq).map_err(|e| e.to_string())?;
        p.represent(&scratch_iq, &repr, &mut out)
            .map_err(|e| e.to_string())
    })?;
    let fft_calls = fft_calls(&p, &iq, iters)?;
    let report = json!({
        "case": case_name,
        "input_shape": p.input_shape(),
        "output_shape": p.output_shape(),
        "iters": iters,
        "threads": 1,
        "cpus_allowed": cpus_allowed(),
        "stages": {
            "spectrum": spectrum,
            "representation": representation,
            "node": node,
            "from_int16": from_int16,
            "fft_calls": fft_calls,
        },
    });
    println!("{report}");
    Ok(())
}

/// Times the frame's range FFTs (one per chirp and channel) and Doppler FFTs (one per channel
/// and range bin) back to back, each out of place from a buffer of the right size, as
/// `Processor::spectrum` calls them for a frame without windows or padding; `null` for a case
/// with range or Doppler padding.
fn fft_calls(p: &Processor, iq: &[Vec<Complex32>], iters: usize) -> Result<Value, String> {
    let ([chirps, _, _, samples], [doppler, _, _, range]) = (p.input_shape(), p.output_shape());
    if samples != range || chirps != doppler {
        return Ok(Value::Null);
    }
    let mut planner = rustfft::FftPlanner::<f32>::new();
    let (range_fft, doppler_fft) = (
        planner.plan_fft_forward(range),
        planner.plan_fft_forward(doppler),
    );
    let scratch_len = range_fft
        .get_immutable_scratch_len()
        .max(doppler_fft.get_immutable_scratch_len());
    let mut scratch = vec![Complex32::ZERO; scratch_len];
    let mut ranged = vec![Complex32::ZERO; iq[0].len()];
    let mut out = vec![Complex32::ZERO; iq[0].len()];
    time(iters, |i| {
        range_fft.process_immutable_with_scratch(&iq[i % iq.len()], &mut ranged, &mut scratch);
        doppler_fft.process_immutable_with_scratch(&ranged, &mut out, &mut scratch);
        Ok(())
    })
}

/// Median, p99, mean and min in milliseconds of `iters` calls after `iters / 10 + 5`
/// warm-up calls (caches, branch predictors, the CPU's clock).
fn time(iters: usize, mut f: impl FnMut(usize) -> Result<(), String>) -> Result<Value, String> {
    for i in 0..iters / 10 + 5 {
        f(i)?;
    }
    let mut ms = Vec::with_capacity(iters);
    for i in 0..iters {
        let t = Instant::now();
        f(i)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    Ok(json!({
        "median_ms": q(0.5),
        "p99_ms": q(0.99),
        "mean_ms": ms.iter().sum::<f64>() / ms.len() as f64,
        "min_ms": ms[0],
    }))
}

/// The CPUs this process may run on, as the kernel reports them (the pinning is the
/// caller's: `taskset` or the bench script's affinity).
fn cpus_allowed() -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .map(|v| v.trim().to_string())
}
