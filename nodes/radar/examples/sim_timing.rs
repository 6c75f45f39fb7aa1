//! Per-frame cost of the radar simulator:
//!
//! ```text
//! cargo build --release --workspace --example sim_timing
//! target/release/examples/sim_timing
//! ```
use gradeflow_radar::sim::{self, SimParams, Synthesizer};
use gradeflow_radar::{BuildingRadar, FmcwConfig};
use gradeflow_scene::Building;
use std::time::Instant;

fn main() {
    let cfg = FmcwConfig::grt_indoor();
    let p = SimParams::default();
    let synth = Synthesizer::new(cfg.clone());
    let mut out = vec![faer::c32::new(0.0, 0.0); 64 * 3 * 4 * 256];
    let (mut t_scene, mut t_synth, mut n_pts) = (0.0, 0.0, 0);
    let (mut n_patches, mut n_clutter) = (0, 0);
    let frames = 100;
    for f in 0..frames {
        let b = Building::generate(f / 10);
        // Drawn once per building (clutter, gain and noise floor), outside the frame's cost.
        let radar = BuildingRadar::new(&b, &p);
        let t0 = Instant::now();
        let scene = b.snapshot(f, 10.0, 12.0);
        let pts = radar.scatterers(&scene, &cfg);
        let t1 = Instant::now();
        synth.synthesize(&pts, radar.params().noise, f, &mut out);
        let t2 = Instant::now();
        t_scene += (t1 - t0).as_secs_f64();
        t_synth += (t2 - t1).as_secs_f64();
        n_pts += pts.len();
        // Outside the timed part: how many of them are the second bounce and clutter.
        n_patches += sim::patches(&scene, &cfg, radar.params()).len();
        n_clutter += radar
            .clutter()
            .scatterers(&scene, &cfg, radar.params())
            .len();
    }
    let n = frames as f64;
    println!(
        "scatterers/frame {:.0} (ghosts {:.1}, clutter {:.1}), scene+rays {:.2} ms, synthesis {:.2} ms",
        n_pts as f64 / n,
        (n_pts - n_patches - n_clutter) as f64 / n,
        n_clutter as f64 / n,
        t_scene / n * 1e3,
        t_synth / n * 1e3
    );
}
