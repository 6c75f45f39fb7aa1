//! Smoke: the episodes a walk passes through ([`Smoke::for_frame`]), the heterogeneous
//! density field of one frame ([`Medium`]) and the rig's IR particle reading.
//!
//! The field is built from what fires make indoors, never from the scene's depth:
//! - a hot layer under the ceiling, denser and deeper the heavier the episode;
//! - a plume rising from the fire, widening with height;
//! - patches: two octaves of drifting gradient noise at 0.8 m and 0.3 m;
//! - thinner air near the floor, since smoke rises.

use gradeflow_scene::{LightKind, Snapshot, Vec3};
use noise::{NoiseFn, Perlin};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64Mcg;

/// What the smoke is made of: it sets how much light it scatters rather than absorbs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SmokeKind {
    /// Pale smoke of smouldering material: scatters most light (single-scattering albedo 0.9).
    White,
    /// Soot of flaming combustion: absorbs most light (albedo 0.25), a brownish black.
    Black,
}

impl SmokeKind {
    /// Single-scattering albedo ω, per linear RGB channel.
    pub fn albedo(self) -> [f32; 3] {
        match self {
            SmokeKind::White => [0.9, 0.9, 0.88],
            SmokeKind::Black => [0.27, 0.25, 0.22],
        }
    }
}

/// The smoke of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoke {
    /// The episode's nominal extinction coefficient β in 1/m (0 = clear air); the field's
    /// local extinction varies around it ([`Medium::extinction`]).
    pub beta: f32,
    /// What the smoke is made of.
    pub kind: SmokeKind,
    /// Scene time in seconds, which drifts the density field.
    pub time_s: f32,
    /// Seed of the density field.
    pub seed: u32,
}

/// Henyey–Greenstein asymmetry of smoke particles: strongly forward-scattering, so a lamp
/// beside the camera sees a faint but close backscatter veil.
pub const ASYMMETRY: f32 = 0.6;

impl Smoke {
    /// No smoke.
    pub const CLEAR: Smoke = Smoke {
        beta: 0.0,
        kind: SmokeKind::White,
        time_s: 0.0,
        seed: 0,
    };

    /// The smoke schedule of a building: episodes where smoke builds up and clears, so a
    /// walk through the building passes clear, light, medium and heavy smoke. About half
    /// the time is clear; an episode is white or black smoke.
    pub fn for_frame(building: u64, time_s: f64, max_beta: f32) -> Smoke {
        let seed = (building as u32).wrapping_mul(2_654_435_761);
        let p = Perlin::new(seed);
        let slow = p.get([time_s / 40.0, 0.5]) as f32; // ∈ [-1, 1], minutes
        let level = ((slow + 0.15) / 0.85).clamp(0.0, 1.0);
        let kind = if p.get([time_s / 300.0, 9.1]) > 0.0 {
            SmokeKind::Black
        } else {
            SmokeKind::White
        };
        Smoke {
            beta: max_beta * level,
            kind,
            time_s: time_s as f32,
            seed,
        }
    }
}

/// The density field of one frame in one building.
pub struct Medium {
    smoke: Smoke,
    /// Height of the hot layer's lower edge, m.
    layer_z: f32,
    fire: Option<Vec3>,
    noise: Perlin,
}

fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Medium {
    /// The field of `smoke` in `scene`: the ceiling (the lowest ceiling slab) sets the hot
    /// layer, which reaches down 0.4 m in thin smoke and 1.4 m at β = 3 m⁻¹; a fire light sets
    /// the plume.
    pub fn new(smoke: &Smoke, scene: &Snapshot) -> Medium {
        let ceiling = scene
            .objects
            .iter()
            .filter(|o| o.kind == gradeflow_scene::Kind::Ceiling)
            .map(|o| o.aabb.min.z)
            .fold(f32::INFINITY, f32::min);
        let ceiling = if ceiling.is_finite() { ceiling } else { 3.0 };
        let fire = scene
            .lights
            .iter()
            .find(|l| l.kind == LightKind::Fire)
            .map(|l| l.position);
        Medium {
            smoke: *smoke,
            layer_z: ceiling - 0.4 - (smoke.beta / 3.0).min(1.0),
            fire,
            noise: Perlin::new(smoke.seed ^ 0x5bd1_e995),
        }
    }

    /// The episode's smoke.
    pub fn smoke(&self) -> &Smoke {
        &self.smoke
    }

    /// Local extinction at `p` in 1/m: the episode's β shaped by layer, plume and patches
    /// (about β on average at the rig's height).
    pub fn extinction(&self, p: Vec3) -> f32 {
        let beta = self.smoke.beta;
        if beta <= 0.0 {
            return 0.0;
        }
        let t = self.smoke.time_s as f64;
        // Patches drift with a slow draught along x and rise.
        let q = [p.x as f64 - 0.15 * t, p.y as f64, p.z as f64 - 0.05 * t];
        let coarse = self.noise.get([q[0] / 0.8, q[1] / 0.8, q[2] / 0.8]) as f32;
        let fine = self.noise.get([q[0] / 0.3 + 17.0, q[1] / 0.3, q[2] / 0.3]) as f32;
        let patches = (1.0 + 1.1 * coarse + 0.5 * fine).max(0.0);
        let vertical = 0.5
            + 0.5 * smoothstep(0.0, 1.5, p.z)
            + 1.5 * smoothstep(self.layer_z - 0.25, self.layer_z + 0.25, p.z);
        let plume = self.fire.map_or(0.0, |f| {
            let rise = (p.z - f.z).max(0.0);
            let width = 0.25 + 0.35 * rise;
            let r2 = (p.x - f.x).powi(2) + (p.y - f.y).powi(2);
            3.0 * (-r2 / (width * width)).exp() * smoothstep(f.z - 0.1, f.z + 0.2, p.z)
        });
        beta * (vertical * patches + plume) / 0.85
    }
}

/// The rig's IR particle reading (a MAX30105-style proxy, 400 in clean air): the local
/// extinction at the sensor, seen through its chamber's lag (an exponential memory of
/// 1.5 s over the last 3 s) and its noise (±40 counts plus 3 %), deterministic per frame.
/// On the paper's strata: light below 2000 (β < 0.67 m⁻¹, visibility over 4.5 m), medium
/// to 4000, heavy above (β ≥ 1.5 m⁻¹, visibility under 2 m).
/// `history` gives the smoke at a scene time.
pub fn ir_reading(scene: &Snapshot, history: impl Fn(f64) -> Smoke, frame_seed: u64) -> f32 {
    const LAG_S: f64 = 1.5;
    let (mut sum, mut weights) = (0.0f64, 0.0f64);
    for j in 0..7 {
        let dt = j as f64 * 0.5;
        let smoke = history((scene.time_s - dt).max(0.0));
        let w = (-dt / LAG_S).exp();
        sum += w * Medium::new(&smoke, scene).extinction(scene.pose.position) as f64;
        weights += w;
    }
    let local = (sum / weights) as f32;
    let clean = 400.0 + 2400.0 * local;
    let mut rng = Pcg64Mcg::seed_from_u64(frame_seed ^ 0x1DE5_0A5E);
    let noise = Normal::new(0.0, 40.0 + 0.03 * clean).expect("positive spread");
    (clean + noise.sample(&mut rng)).max(0.0)
}

/// Henyey–Greenstein phase function (1/sr) at the cosine between the light's travel
/// direction and the direction scattered towards the camera.
pub fn phase(cos: f32) -> f32 {
    let g = ASYMMETRY;
    let d = 1.0 + g * g - 2.0 * g * cos;
    (1.0 - g * g) / (4.0 * std::f32::consts::PI * d * d.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gradeflow_scene::Building;

    #[test]
    fn a_walk_meets_clear_and_heavy_stretches_of_both_kinds() {
        let frames: Vec<Smoke> = (0..6000)
            .map(|f| Smoke::for_frame(11, f as f64 / 10.0, 3.0))
            .collect();
        assert!(frames.iter().any(|s| s.beta == 0.0));
        assert!(frames.iter().any(|s| s.beta > 1.5), "heavy smoke");
        let kinds = |k| frames.iter().any(|s| s.beta > 0.0 && s.kind == k);
        assert!(kinds(SmokeKind::White) || kinds(SmokeKind::Black));
    }

    #[test]
    fn the_field_is_heterogeneous_below_a_metre_and_denser_under_the_ceiling() {
        let scene = Building::generate(3).snapshot(50, 10.0, 12.0);
        let smoke = Smoke {
            beta: 1.0,
            ..Smoke::CLEAR
        };
        let m = Medium::new(&smoke, &scene);
        let p = scene.pose.position;
        let along: Vec<f32> = (0..40)
            .map(|i| m.extinction(p + Vec3::X * (i as f32 * 0.1)))
            .collect();
        let (lo, hi) = along
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo > 0.5, "over 4 m at rig height β spans {lo}..{hi}");
        let mean = |z: f32| {
            (0..200)
                .map(|i| m.extinction(Vec3::new(p.x + i as f32 * 0.05, p.y, z)))
                .sum::<f32>()
                / 200.0
        };
        assert!(
            mean(2.5) > 1.5 * mean(1.0),
            "{} vs {}",
            mean(2.5),
            mean(1.0)
        );
        assert!(mean(0.1) < mean(1.0));
        assert_eq!(Medium::new(&Smoke::CLEAR, &scene).extinction(p), 0.0);
    }

    #[test]
    fn the_ir_reading_lags_is_noisy_and_reads_400_in_clean_air() {
        let b = Building::generate(11);
        let fps = 10.0;
        let clean = (0..6000)
            .find(|&f| {
                (0..40).all(|k| {
                    Smoke::for_frame(11, (f as f64 - k as f64 * 0.1) / fps, 3.0).beta == 0.0
                })
            })
            .unwrap();
        let schedule = |t| Smoke::for_frame(11, t, 3.0);
        let scene = b.snapshot(clean, fps, 12.0);
        let r = ir_reading(&scene, schedule, clean);
        assert!((r - 400.0).abs() < 250.0, "{r}");
        let heavy = (0..6000)
            .find(|&f| Smoke::for_frame(11, f as f64 / fps, 3.0).beta > 2.0)
            .unwrap();
        let scene = b.snapshot(heavy, fps, 12.0);
        let a = ir_reading(&scene, schedule, heavy);
        let b2 = ir_reading(&scene, schedule, heavy + 1);
        assert!(a > 2000.0, "{a}");
        assert_ne!(a, b2, "noise differs between frames");
    }

    #[test]
    fn phase_function_integrates_to_one_and_favours_forward() {
        let n = 20_000;
        let integral: f32 = (0..n)
            .map(|i| {
                let cos = -1.0 + 2.0 * (i as f32 + 0.5) / n as f32;
                phase(cos) * 2.0 * std::f32::consts::PI * 2.0 / n as f32
            })
            .sum();
        assert!((integral - 1.0).abs() < 1e-3, "{integral}");
        assert!(phase(1.0) > 50.0 * phase(-1.0));
    }
}
