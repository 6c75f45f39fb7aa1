//! Clutter: the small static things a building is full of (light fittings, pipes, cable
//! trays, sockets, door handles, bins) that the box scene does not model.
//!
//! They are point scatterers on and just off the walls, floor and ceiling, drawn once per
//! building from its seed, so every frame of a building sees the same ones and another
//! building different ones. They are radar-only: far too small for the camera (a few
//! centimetres), and metal edges and corners that return far more at 77 GHz than their
//! size suggests.
//!
//! Numbers: [`DENSITY`] 0.25 per m² of surface (one every 4 m², a fitting, a socket or a
//! pipe bracket per few square metres of an office); RCS log-uniform over −35 to −10 dBsm
//! (0.3 to 100 cm²): from a bolt head or socket (a 1 cm metal sphere, πa² = 3·10⁻⁴ m²)
//! to a lamp housing or pipe elbow (≈ 0.1 m²), so clutter is about as strong as a wall
//! patch seen off-normal and well below a person (≈ 0.1–1 m² at 77 GHz). They stand
//! 2–25 cm off their surface (mounted fittings, pipes on brackets).

use crate::config::FmcwConfig;
use crate::sim::{Scatterer, SimParams, point_target, sight};
use gradeflow_scene::{Building, Kind, Ray, Snapshot, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::f64::consts::TAU;

/// Clutter scatterers per m² of wall, floor and ceiling surface.
pub const DENSITY: f64 = 0.25;

/// Range of their radar cross-section, dBsm (drawn log-uniformly).
pub const RCS_DBSM: (f64, f64) = (-35.0, -10.0);

/// How far they stand off their surface, m.
pub const STANDOFF_M: (f32, f32) = (0.02, 0.25);

/// One small scatterer fixed in the building.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutterPoint {
    /// Position, world coordinates, m.
    pub at: Vec3,
    /// Radar cross-section, m².
    pub rcs: f64,
    /// Its phase, radians.
    pub phase: f64,
}

/// A building's clutter.
#[derive(Debug, Clone, PartialEq)]
pub struct Clutter {
    /// The scatterers, fixed in the building.
    pub points: Vec<ClutterPoint>,
}

impl Clutter {
    /// The clutter of `building`, drawn from its seed: the same building always gets the
    /// same clutter.
    pub fn generate(building: &Building) -> Clutter {
        let mut rng = Pcg64Mcg::seed_from_u64(building.seed ^ 0xC1A7_7E55_0DDB_A110);
        let mut points = Vec::new();
        for o in &building.objects {
            let (b, e) = (o.aabb, o.aabb.max - o.aabb.min);
            // (axis the face is normal to, outward sign) of the faces that bear clutter.
            let faces: &[(usize, f32)] = match o.kind {
                Kind::Floor => &[(2, 1.0)],
                Kind::Ceiling => &[(2, -1.0)],
                Kind::Wall if e.x <= e.y => &[(0, 1.0), (0, -1.0)],
                Kind::Wall => &[(1, 1.0), (1, -1.0)],
                _ => continue,
            };
            for &(axis, sign) in faces {
                let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
                let area = (e[a1] * e[a2]) as f64;
                // Round the expected count up or down at random, so that it is right on average.
                let expected = area * DENSITY;
                let n = expected as usize + rng.random_bool(expected.fract()) as usize;
                for _ in 0..n {
                    let mut at = Vec3::ZERO;
                    at[a1] = rng.random_range(b.min[a1]..=b.max[a1]);
                    at[a2] = rng.random_range(b.min[a2]..=b.max[a2]);
                    let face = if sign > 0.0 { b.max[axis] } else { b.min[axis] };
                    at[axis] = face + sign * rng.random_range(STANDOFF_M.0..=STANDOFF_M.1);
                    let dbsm = rng.random_range(RCS_DBSM.0..=RCS_DBSM.1);
                    points.push(ClutterPoint {
                        at,
                        rcs: 10f64.powf(dbsm / 10.0),
                        phase: rng.random_range(0.0..TAU),
                    });
                }
            }
        }
        Clutter { points }
    }

    /// The clutter the rig sees in `scene`: in the field of view, within range and not
    /// hidden behind anything.
    pub fn scatterers(&self, scene: &Snapshot, cfg: &FmcwConfig, p: &SimParams) -> Vec<Scatterer> {
        let pose = scene.pose;
        let max_range = cfg.max_range() * 0.98;
        self.points
            .iter()
            .filter_map(|c| {
                let s = sight(&pose, c.at, p);
                if !s.in_view || s.range > max_range {
                    return None;
                }
                let ray = Ray::new(pose.position, s.dir);
                if scene.cast(&ray, s.range as f32 - 1e-3).is_some() {
                    return None;
                }
                // Static: it closes at the rig's own speed along the line of sight.
                let radial_velocity = -pose.velocity.dot(s.dir) as f64;
                Some(point_target(
                    p,
                    s.range,
                    s.u,
                    s.w,
                    c.rcs,
                    radial_velocity,
                    c.phase,
                ))
            })
            .collect()
    }
}
