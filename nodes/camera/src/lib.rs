//! The camera simulator: the scene the radar sees, through a pinhole camera mounted with
//! it, with smoke.
//!
//! - Ground-truth depth is metric z-depth along the optical axis in float32 metres
//!   (ROS REP 118), NaN where there is no return within `max_depth`.
//! - Smoke follows Beer–Lambert: transmission `T = exp(-β·d)` with the extinction β
//!   modulated by Perlin noise, and airlight `A` scattered in: `I = J·T + A·(1 − T)`.
//!   Smoke degrades only the RGB image, never the depth or the radar.
//! - An IR particle-sensor reading stands in for the paper's MAX30105: light smoke below
//!   2000, medium up to 4000, heavy above.
//!
//! The `gradeflow-camera` node is [`contract`] and [`run`] (the `node` module), which
//! `main` runs and `tests/in_process.rs` runs in the test process; [`replay`] reads the
//! image sequences its `replay` mode plays.

#![warn(missing_docs)]

mod node;
pub mod replay;

pub use node::{CameraParams, contract, run};

use gradeflow_scene::{Ray, Snapshot, Vec3};
use noise::{NoiseFn, Perlin};

/// IR sensor thresholds of the paper's smoke strata: below this is light smoke.
pub const IR_LIGHT_MAX: f32 = 2000.0;
/// Below this (and from [`IR_LIGHT_MAX`]) is medium smoke; from here on, heavy.
pub const IR_MEDIUM_MAX: f32 = 4000.0;

/// Pinhole intrinsics in pixels; the optical axis is the sensor frame's forward (y) axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Focal length along x, in pixels.
    pub fx: f32,
    /// Focal length along y, in pixels.
    pub fy: f32,
    /// Principal point, x (pixels from the left edge).
    pub cx: f32,
    /// Principal point, y (pixels from the top edge).
    pub cy: f32,
}

impl Intrinsics {
    /// Square pixels with the given horizontal field of view, principal point centred.
    pub fn with_hfov(width: usize, height: usize, hfov_deg: f32) -> Intrinsics {
        let fx = width as f32 / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Intrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f32 / 2.0,
            cy: height as f32 / 2.0,
        }
    }

    /// `[fx, fy, cx, cy]`, the layout of the camera's `intrinsics` output.
    pub fn as_array(&self) -> [f32; 4] {
        [self.fx, self.fy, self.cx, self.cy]
    }

    /// Sensor-frame direction (not normalised, forward component 1) through pixel centre (u, v).
    pub fn ray_dir(&self, u: usize, v: usize) -> Vec3 {
        Vec3::new(
            (u as f32 + 0.5 - self.cx) / self.fx,
            1.0,
            -(v as f32 + 0.5 - self.cy) / self.fy,
        )
    }
}

/// Smoke at one frame: mean extinction β (1/m) and where the Perlin field is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoke {
    /// Mean extinction coefficient β in 1/m (0 = clear air).
    pub beta: f32,
    /// Airlight, linear RGB.
    pub airlight: [f32; 3],
    /// Scene time in seconds, which drifts the density field.
    pub time_s: f32,
    /// Seed of the Perlin density field.
    pub seed: u32,
}

impl Smoke {
    /// No smoke, with the default grey airlight.
    pub const CLEAR: Smoke = Smoke {
        beta: 0.0,
        airlight: [0.8, 0.8, 0.8],
        time_s: 0.0,
        seed: 0,
    };

    /// The smoke schedule of a building: episodes where smoke builds up and clears, so a
    /// walk through the building passes clear, light, medium and heavy smoke.
    pub fn for_frame(building: u64, time_s: f64, max_beta: f32) -> Smoke {
        let seed = (building as u32).wrapping_mul(2_654_435_761);
        let p = Perlin::new(seed);
        // A slow envelope (minutes) times a positive gate: about half the time is clear.
        let slow = p.get([time_s / 40.0, 0.5]) as f32; // ∈ [-1, 1]
        let level = ((slow + 0.15) / 0.85).clamp(0.0, 1.0);
        let grey = 0.7 + 0.2 * (p.get([3.3, time_s / 60.0]) as f32).abs();
        Smoke {
            beta: max_beta * level,
            airlight: [grey, grey, grey * 0.97],
            time_s: time_s as f32,
            seed,
        }
    }

    /// The IR particle reading for this density (a monotone proxy of the MAX30105's):
    /// β = 0.08 → ≈ 1500 (light), 0.14 → ≈ 2400 (medium), 0.26 → ≈ 4000 (heavy).
    pub fn ir_reading(&self) -> f32 {
        400.0 + 14_000.0 * self.beta
    }
}

/// A rendered frame: RGB with and without smoke, depth, and the smoke reading.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Row-major `[height, width, 3]` sRGB bytes, through smoke.
    pub rgb: Vec<u8>,
    /// The same view without smoke.
    pub clear: Vec<u8>,
    /// Row-major `[height, width]` z-depth in metres, NaN where invalid.
    pub depth: Vec<f32>,
    /// The IR particle reading of this frame's smoke ([`Smoke::ir_reading`]).
    pub ir: f32,
    /// Mean transmission over valid pixels (1 = clear).
    pub mean_transmission: f32,
}

/// A pinhole camera with a depth limit, and the surface texture it renders.
pub struct Camera {
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
    /// Depths beyond this are invalid (by default the radar's unambiguous range).
    pub max_depth: f32,
    texture: Perlin,
}

/// Linear → sRGB encoding through a 4096-entry table (a powf per channel costs more than
/// the ray cast).
fn to_srgb(x: f32) -> u8 {
    static LUT: std::sync::OnceLock<[u8; 4096]> = std::sync::OnceLock::new();
    let lut = LUT.get_or_init(|| {
        std::array::from_fn(|i| {
            let x = i as f32 / 4095.0;
            let s = if x <= 0.003_130_8 {
                12.92 * x
            } else {
                1.055 * x.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0 + 0.5) as u8
        })
    });
    lut[(x.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize]
}

impl Camera {
    /// A camera of `intrinsics` whose depth is invalid beyond `max_depth` metres.
    pub fn new(intrinsics: Intrinsics, max_depth: f32) -> Camera {
        Camera {
            intrinsics,
            max_depth,
            texture: Perlin::new(7),
        }
    }

    /// Render `scene` in the smoke its building's schedule gives at that time.
    pub fn render_scheduled(&self, scene: &Snapshot, max_beta: f32) -> (Smoke, Rendered) {
        let smoke = Smoke::for_frame(scene.building, scene.time_s, max_beta);
        let rendered = self.render(scene, &smoke);
        (smoke, rendered)
    }

    /// Render `scene` through `smoke`: RGB with and without it, z-depth, the smoke reading.
    pub fn render(&self, scene: &Snapshot, smoke: &Smoke) -> Rendered {
        let k = &self.intrinsics;
        let n = k.width * k.height;
        let mut out = Rendered {
            rgb: vec![0; n * 3],
            clear: vec![0; n * 3],
            depth: vec![f32::NAN; n],
            ir: smoke.ir_reading(),
            mean_transmission: 1.0,
        };
        let pose = scene.pose;
        let (_, forward, _) = pose.axes();
        // Light from the ceiling, slightly behind the camera.
        let light = (Vec3::Z * 2.0 - forward).normalize();
        let density = Perlin::new(smoke.seed ^ 0x5bd1_e995);
        let (mut t_sum, mut t_n) = (0.0f64, 0usize);
        for v in 0..k.height {
            for u in 0..k.width {
                let i = v * k.width + u;
                let d_sensor = k.ray_dir(u, v);
                let ray = Ray::new(pose.position, pose.to_world(d_sensor));
                let hit = scene.cast(&ray, scene.horizon);
                let (colour, dist) = match hit {
                    Some(h) => {
                        let obj = &scene.objects[h.object as usize];
                        let p = ray.at(h.t);
                        let tex = 1.0
                            + 0.12
                                * self.texture.get([
                                    p.x as f64 * 3.0,
                                    p.y as f64 * 3.0,
                                    p.z as f64 * 3.0,
                                ]) as f32;
                        let shade = (0.35 + 0.65 * h.normal.dot(light).max(0.0)) * tex;
                        let z = h.t / d_sensor.length(); // distance along the optical axis
                        if z <= self.max_depth {
                            out.depth[i] = z;
                        }
                        (obj.material.albedo.map(|a| a * shade), h.t)
                    }
                    None => ([0.05, 0.05, 0.05], scene.horizon),
                };
                let beta = if smoke.beta > 0.0 {
                    let mid = ray.at(dist * 0.5);
                    let m = density.get([
                        mid.x as f64 * 0.4,
                        mid.y as f64 * 0.4,
                        (mid.z as f64 + smoke.time_s as f64 * 0.1) * 0.4,
                    ]);
                    smoke.beta * (1.0 + 0.6 * m as f32).max(0.1)
                } else {
                    0.0
                };
                let t = (-beta * dist).exp();
                if !out.depth[i].is_nan() {
                    t_sum += t as f64;
                    t_n += 1;
                }
                for (c, (&j, &a)) in colour.iter().zip(&smoke.airlight).enumerate() {
                    out.clear[i * 3 + c] = to_srgb(j);
                    out.rgb[i * 3 + c] = to_srgb(j * t + a * (1.0 - t));
                }
            }
        }
        if t_n > 0 {
            out.mean_transmission = (t_sum / t_n as f64) as f32;
        }
        out
    }
}

/// The smoke stratum of an IR reading, as in the paper.
pub fn stratum(ir: f32) -> &'static str {
    if ir < IR_LIGHT_MAX {
        "light"
    } else if ir < IR_MEDIUM_MAX {
        "medium"
    } else {
        "heavy"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gradeflow_scene::Building;

    fn camera() -> Camera {
        Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 11.18)
    }

    /// A rig at 1 m height facing +x, and a wall 4 m ahead.
    fn wall_ahead() -> Snapshot {
        use gradeflow_scene::{Aabb, Kind, Material, Object, Pose};
        let wall = Object {
            aabb: Aabb::new(Vec3::new(4.0, -50.0, -50.0), Vec3::new(4.1, 50.0, 50.0)),
            kind: Kind::Wall,
            material: Material {
                albedo: [0.5; 3],
                diffuse: 0.02,
                specular: 0.6,
                shininess: 40.0,
            },
            velocity: Vec3::ZERO,
        };
        let pose = Pose {
            position: Vec3::new(0.0, 0.0, 1.0),
            yaw: 0.0,
            velocity: Vec3::ZERO,
        };
        Snapshot::new(0, 0, 0.0, pose, vec![wall], 12.0)
    }

    #[test]
    fn depth_is_metric_along_the_optical_axis() {
        // Every pixel sees the wall at 4 m z-depth, though slant ranges reach 5.6 m at the corners.
        let r = camera().render(&wall_ahead(), &Smoke::CLEAR);
        assert!(
            r.depth.iter().all(|d| (d - 4.0).abs() < 1e-3),
            "{:?}",
            &r.depth[..4]
        );
        let far = Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 3.0)
            .render(&wall_ahead(), &Smoke::CLEAR);
        assert!(
            far.depth.iter().all(|d| d.is_nan()),
            "beyond max_depth is invalid"
        );
    }

    #[test]
    fn transmission_follows_beer_lambert() {
        let beta = 0.2;
        let r = camera().render(
            &wall_ahead(),
            &Smoke {
                beta,
                ..Smoke::CLEAR
            },
        );
        // The mean over pixels of exp(-β(1 ± 0.6·m)·slant) stays near exp(-β·4.x m).
        let (lo, hi) = ((-beta * 1.6 * 5.7f32).exp(), (-beta * 0.4 * 4.0f32).exp());
        assert!(
            r.mean_transmission > lo && r.mean_transmission < hi,
            "{}",
            r.mean_transmission
        );
        let centre = camera().render(
            &wall_ahead(),
            &Smoke {
                beta,
                seed: 1,
                ..Smoke::CLEAR
            },
        );
        assert!((centre.mean_transmission - r.mean_transmission).abs() < 0.2);
    }

    #[test]
    fn smoke_degrades_rgb_but_not_depth() {
        let b = Building::generate(5);
        let scene = b.snapshot(10, 10.0, 12.2);
        let clear = camera().render(&scene, &Smoke::CLEAR);
        let heavy = camera().render(
            &scene,
            &Smoke {
                beta: 0.3,
                ..Smoke::CLEAR
            },
        );
        assert_eq!(
            clear.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
            heavy.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(clear.rgb, clear.clear);
        assert_eq!(heavy.clear, clear.rgb);
        assert_ne!(heavy.rgb, clear.rgb);
        assert!(heavy.mean_transmission < 0.8 && clear.mean_transmission == 1.0);
        // Heavy smoke washes contrast out toward the airlight.
        let spread = |img: &[u8]| {
            let m = img.iter().map(|&x| x as f64).sum::<f64>() / img.len() as f64;
            (img.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / img.len() as f64).sqrt()
        };
        assert!(spread(&heavy.rgb) < spread(&clear.rgb));
    }

    #[test]
    fn ir_reading_strata_follow_the_paper_thresholds() {
        assert_eq!(
            stratum(
                Smoke {
                    beta: 0.08,
                    ..Smoke::CLEAR
                }
                .ir_reading()
            ),
            "light"
        );
        assert_eq!(
            stratum(
                Smoke {
                    beta: 0.14,
                    ..Smoke::CLEAR
                }
                .ir_reading()
            ),
            "medium"
        );
        assert_eq!(
            stratum(
                Smoke {
                    beta: 0.30,
                    ..Smoke::CLEAR
                }
                .ir_reading()
            ),
            "heavy"
        );
    }

    #[test]
    fn a_walk_through_a_building_meets_clear_and_smoky_stretches() {
        let betas: Vec<f32> = (0..3000)
            .map(|f| Smoke::for_frame(11, f as f64 / 10.0, 0.32).beta)
            .collect();
        assert!(betas.contains(&0.0));
        assert!(betas.iter().any(|b| *b > 0.26));
    }
}
