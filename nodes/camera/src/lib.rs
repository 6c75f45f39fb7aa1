//! The camera simulator: the scene the radar sees, through a pinhole camera mounted with
//! it, lit by the building's lights and the rig's headlamp, through smoke, onto a sensor.
//!
//! - Ground-truth depth is metric z-depth along the optical axis in float32 metres
//!   (ROS REP 118), NaN where there is no return within `max_depth`.
//! - Smoke ([`smoke`]) is a heterogeneous field (hot layer, plume, sub-metre patches) of
//!   white or black smoke up to β = 3 m⁻¹, ray-marched per tile ([`volume`]) with single
//!   scattering of every light through a Henyey–Greenstein phase function ([`lighting`]):
//!   the headlamp's backscatter veil, room and exit lights, fire glow. Forward scattering
//!   blurs what is seen more the thicker the smoke. Nothing in it is computed from depth;
//!   smoke degrades only the RGB image, never the depth or the radar.
//! - The sensor ([`sensor`]) auto-exposes, adds Poisson–Gaussian noise, blooms and clips.
//! - The rig's IR particle reading stands in for the paper's MAX30105: local to the rig,
//!   lagging and noisy; light smoke below 2000, medium up to 4000, heavy above.
//!
//! The `gradeflow-camera` node is [`contract`] and [`run`] (the `node` module), which
//! `main` runs and `tests/in_process.rs` runs in the test process; [`replay`] reads the
//! image sequences its `replay` mode plays.

#![warn(missing_docs)]

pub mod lighting;
mod node;
mod render;
pub mod replay;
pub mod sensor;
pub mod smoke;
pub mod volume;

pub use node::{CameraParams, contract, run};
pub use render::{Camera, Rendered};
pub use smoke::{Smoke, SmokeKind};

use gradeflow_scene::Vec3;

/// Default peak extinction of the smoke schedule, 1/m: visibility down to about 1 m, as in
/// real heavy smoke.
pub const MAX_BETA: f32 = 3.0;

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
    use gradeflow_scene::{Building, Snapshot};

    fn camera() -> Camera {
        Camera::new(Intrinsics::with_hfov(256, 128, 90.0), 11.18)
    }

    /// A rig at 1 m height facing +x, and a wall 4 m ahead, lit by the headlamp alone.
    fn wall_ahead() -> Snapshot {
        wall_at(4.0)
    }

    /// A rig at 1 m height facing +x, and a wall `x` m ahead, lit by the headlamp alone.
    fn wall_at(x: f32) -> Snapshot {
        use gradeflow_scene::{Aabb, Kind, Material, Object, Pose};
        let wall = Object {
            aabb: Aabb::new(Vec3::new(x, -50.0, -50.0), Vec3::new(x + 0.1, 50.0, 50.0)),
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

    fn smoke(beta: f32) -> Smoke {
        Smoke {
            beta,
            ..Smoke::CLEAR
        }
    }

    fn luminance(img: &[u8]) -> Vec<f32> {
        img.chunks_exact(3)
            .map(|c| 0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32)
            .collect()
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
    fn transmission_falls_with_extinction_and_dense_smoke_hides_the_wall() {
        let t = |beta| {
            camera()
                .render(&wall_ahead(), &smoke(beta))
                .mean_transmission
        };
        let (thin, medium, dense) = (t(0.1), t(0.7), t(3.0));
        assert!(thin > 0.4 && thin < 1.0, "{thin}");
        assert!(medium < thin && dense < medium, "{thin} {medium} {dense}");
        assert!(dense < 1e-3, "β = 3 over 4 m: {dense}");
        assert_eq!(t(0.0), 1.0);
    }

    #[test]
    fn smoke_degrades_rgb_but_not_depth() {
        let b = Building::generate(5);
        let scene = b.snapshot(10, 10.0, 12.2);
        let clear = camera().render(&scene, &Smoke::CLEAR);
        let heavy = camera().render(&scene, &smoke(1.5));
        assert_eq!(
            clear.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
            heavy.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(
            Some(&clear.rgb),
            clear.clear.as_ref(),
            "no smoke: the same image, noise and all"
        );
        assert_eq!(heavy.clear, clear.clear);
        assert_ne!(heavy.rgb, clear.rgb);
        assert!(heavy.mean_transmission < 0.5 && clear.mean_transmission == 1.0);
    }

    #[test]
    fn dense_smoke_hides_what_lies_beyond_a_few_metres() {
        // v3 wrote depth into the image: one grey airlight, transmission exp(−β·d) with one
        // density per ray and no noise, so each pixel's shift toward the airlight gave its
        // depth. In dense smoke here the veil builds up within a few 1/β and the image no
        // longer depends on how far the wall is: a wall at 3 m and one at 9 m look the same.
        let at = |x, beta| luminance(&camera().render(&wall_at(x), &smoke(beta)).rgb);
        let (near, far) = (at(3.0, 2.5), at(9.0, 2.5));
        let mean_abs = near
            .iter()
            .zip(&far)
            .map(|(a, b)| (a - b).abs())
            .sum::<f32>()
            / near.len() as f32;
        assert!(mean_abs < 3.0, "mean |Δ| {mean_abs} of 255");
        // In clear air they differ, of course.
        assert_ne!(at(3.0, 0.0), at(9.0, 0.0));
    }

    #[test]
    fn the_smoke_field_not_the_depth_shapes_the_veil() {
        // A flat wall at one depth: in a homogeneous medium every field seed would give the
        // same image. Here the patches and the layer move the veil across it.
        let scene = wall_ahead();
        let render = |seed| {
            let s = Smoke { seed, ..smoke(0.5) };
            luminance(&camera().render(&scene, &s).rgb)
        };
        let (a, b) = (render(1), render(2));
        let mean_abs = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
        assert!(mean_abs > 4.0, "mean |Δ| between fields {mean_abs} of 255");
    }

    #[test]
    fn clear_rooms_are_lit_like_photographs_and_dark_buildings_are_dark() {
        // The same frame with and without the building's lights: they brighten the scene
        // before auto-exposure; after it, the unlit one is exposed up and noisier.
        let scene = Building::generate(4).snapshot(60, 10.0, 12.2);
        assert!(!scene.lights.is_empty());
        let dark = scene.clone().with_lights(vec![]);
        let lit = luminance(&camera().render(&scene, &Smoke::CLEAR).rgb);
        let unlit = luminance(&camera().render(&dark, &Smoke::CLEAR).rgb);
        let mean = |x: &[f32]| x.iter().sum::<f32>() / x.len() as f32;
        assert!(mean(&lit) > 40.0 && mean(&lit) < 200.0, "{}", mean(&lit));
        assert_ne!(lit, unlit);
    }

    #[test]
    fn ir_reading_strata_follow_the_paper_thresholds() {
        assert_eq!(stratum(1500.0), "light");
        assert_eq!(stratum(2400.0), "medium");
        assert_eq!(stratum(4000.0), "heavy");
    }
}
