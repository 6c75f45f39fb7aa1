//! The status lines `gradeflow run` prints every `status_interval`: rate, latency, drops,
//! restarts and CPU per frame of each node.

use super::child::State;
use super::{Supervisor, process};
use std::time::Instant;

impl Supervisor<'_> {
    pub(super) fn print_status(&mut self) {
        let elapsed = self.started.elapsed().as_secs_f64();
        let mut out = format!("── {} t={elapsed:.1}s", self.graph.name());
        for p in &mut self.procs {
            let frames = p.carried.frames + p.stats.frames();
            let (t0, f0) = p.last_status;
            let dt = t0.elapsed().as_secs_f64();
            if dt > 0.0 {
                p.hz = frames.saturating_sub(f0) as f64 / dt;
            }
            p.last_status = (Instant::now(), frames);
            let cpu_ms = p.carried.cpu.as_secs_f64() * 1e3
                + match p.state {
                    State::Running { pid } => {
                        process::live_cpu(pid).map_or(0.0, |c| c.as_secs_f64() * 1e3)
                    }
                    _ => 0.0,
                };
            let per_frame = if frames > 0 {
                cpu_ms / frames as f64
            } else {
                0.0
            };
            let state = match p.state {
                State::Running { .. } => "running",
                State::Restarting { .. } => "restarting",
                State::Finished => "finished",
                State::Failed => "FAILED",
                State::Stopped => "stopped",
            };
            out.push_str(&format!(
                "\n  {:<14} {:>8.1} Hz  lat p50 {:>7.2} p99 {:>7.2} ms  drop {:>6}  restarts {}  cpu {:>6.2} ms/frame  {state}",
                p.id,
                p.hz,
                p.stats.latency_p50_ns as f64 / 1e6,
                p.stats.latency_p99_ns as f64 / 1e6,
                p.carried.dropped() + p.stats.dropped(),
                p.restarts,
                per_frame,
            ));
        }
        eprintln!("{out}");
    }
}
