//! The second bounce: multipath ghosts, by the image-source method.
//!
//! At 77 GHz (λ ≈ 3.9 mm) painted walls and screed floors are smooth enough to act as
//! mirrors, so the radar also sees an object P along rig → mirror → P → mirror → rig. That
//! path is the direct path to P's mirror image P′: the ghost appears at range |P′ − rig|
//! and in P′'s direction, i.e. *behind* the wall or *below* the floor, where nothing is.
//!
//! Its amplitude is the patch's own (same RCS, reused from the direct ray) with the antenna
//! gain and the R⁻² of the image's direction and range, times Γ² for the two reflections,
//! taking the surface's `specular` coefficient as its power reflectance |Γ|² (wall 0.6,
//! floor 0.4): so a ghost is at least 4.4 dB (wall) or 8 dB (floor) below a direct
//! return at the same range, and more for the longer path. A ghost counts only if the
//! specular point lies on the mirror's face and both legs are free (the leg from the mirror
//! to P may end on any face of P's object).
//!
//! Left out: the single-bounce paths (rig → mirror → P → rig and the reverse, at range
//! (R + R′)/2) leave towards one direction and return from the other, and the virtual
//! array model has one direction per path; ghosts of walls in walls (the corridor's own
//! image) are left out too, so that the budget goes to compact objects (furniture, people,
//! stairs) whose ghosts look like objects.

use crate::config::FmcwConfig;
use crate::sim::{Patch, Scatterer, SimParams, antenna_gain, sight};
use gradeflow_scene::{Kind, Ray, Snapshot, Vec3};

/// Ghosts kept per frame, the strongest first: enough for the images of the few objects
/// near the mirrors, few enough to cost a small share of the frame's ~2000 scatterers.
pub const MAX_GHOSTS: usize = 48;

/// Walls used as mirrors per frame, the nearest first (with the floor): the corridor's two
/// sides and whatever the rig faces; farther walls give weaker ghosts beyond the range.
pub const MIRROR_WALLS: usize = 4;

/// A mirror: one face of a wall or floor box, facing the rig.
#[derive(Debug, Clone, Copy)]
struct Mirror {
    /// Axis the face is normal to.
    axis: usize,
    /// The face's coordinate along `axis`.
    coord: f32,
    /// The box, for the extent of the face along the other axes.
    object: u32,
    /// Power reflectance |Γ|².
    reflectance: f64,
}

impl Mirror {
    fn image(&self, p: Vec3) -> Vec3 {
        let mut q = p;
        q[self.axis] = 2.0 * self.coord - p[self.axis];
        q
    }

    fn mirrored(&self, v: Vec3) -> Vec3 {
        let mut q = v;
        q[self.axis] = -v[self.axis];
        q
    }
}

/// The faces of the floor and the nearest walls that face the rig.
fn mirrors(scene: &Snapshot) -> Vec<Mirror> {
    let rig = scene.pose.position;
    let mut walls: Vec<(f32, Mirror)> = Vec::new();
    let mut out = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        let b = o.aabb;
        let axis = match o.kind {
            Kind::Floor => 2,
            // A wall's face is normal to its thinnest side.
            Kind::Wall => {
                let e = b.max - b.min;
                if e.x <= e.y && e.x <= e.z {
                    0
                } else if e.y <= e.z {
                    1
                } else {
                    2
                }
            }
            _ => continue,
        };
        let coord = if rig[axis] >= b.max[axis] {
            b.max[axis]
        } else if rig[axis] <= b.min[axis] {
            b.min[axis]
        } else {
            continue;
        };
        let m = Mirror {
            axis,
            coord,
            object: i as u32,
            reflectance: o.material.specular as f64,
        };
        match o.kind {
            Kind::Floor => out.push(m),
            _ => walls.push((b.distance(rig), m)),
        }
    }
    walls.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.extend(walls.iter().take(MIRROR_WALLS).map(|&(_, m)| m));
    out
}

/// A ghost before the visibility check.
struct Candidate {
    scatterer: Scatterer,
    /// The specular point on the mirror.
    bounce: Vec3,
    mirror: u32,
    patch: Patch,
}

/// The [`MAX_GHOSTS`] strongest ghosts of the compact objects among `patches` (the direct
/// returns of `scene`) in the floor and the nearest walls.
pub fn ghosts(
    scene: &Snapshot,
    patches: &[Patch],
    cfg: &FmcwConfig,
    p: &SimParams,
) -> Vec<Scatterer> {
    let pose = scene.pose;
    let rig = pose.position;
    let max_range = cfg.max_range() * 0.98;
    let mirrors = mirrors(scene);
    let mut candidates = Vec::new();
    for patch in patches {
        let obj = &scene.objects[patch.object as usize];
        if !matches!(obj.kind, Kind::Furniture | Kind::Person | Kind::Stair) {
            continue;
        }
        for m in &mirrors {
            let a = m.axis;
            // P must be on the rig's side of the mirror.
            if (patch.at[a] - m.coord) * (rig[a] - m.coord) <= 0.0 {
                continue;
            }
            let image = m.image(patch.at);
            let s = sight(&pose, image, p);
            if !s.in_view || s.range > max_range {
                continue;
            }
            // Where the line to the image crosses the mirror's plane, on its face.
            let t = (m.coord - rig[a]) / (image[a] - rig[a]);
            let bounce = rig + (image - rig) * t;
            let face = scene.objects[m.object as usize].aabb;
            let on_face = (0..3)
                .filter(|&k| k != a)
                .all(|k| bounce[k] >= face.min[k] && bounce[k] <= face.max[k]);
            if !on_face {
                continue;
            }
            let g = antenna_gain(s.u, s.w);
            let amplitude =
                p.gain * m.reflectance * g * g * patch.rcs.max(0.0).sqrt() / (s.range * s.range);
            let rel_velocity = m.mirrored(obj.velocity) - pose.velocity;
            candidates.push(Candidate {
                scatterer: Scatterer {
                    range: s.range,
                    radial_velocity: rel_velocity.dot(s.dir) as f64,
                    u: s.u,
                    w: s.w,
                    amplitude,
                    // Two reflections, each turning the phase by π: the patch's own speckle.
                    phase: patch.scatterer.phase,
                },
                bounce,
                mirror: m.object,
                patch: *patch,
            });
        }
    }
    candidates.sort_by(|a, b| b.scatterer.amplitude.total_cmp(&a.scatterer.amplitude));
    // Casting both legs of every candidate would cost more than the ray grid: try the
    // strongest few times the budget.
    candidates
        .iter()
        .take(4 * MAX_GHOSTS)
        .filter(|c| legs_are_free(scene, c))
        .take(MAX_GHOSTS)
        .map(|c| c.scatterer)
        .collect()
}

/// Whether the rig sees the specular point on the mirror first, and the specular point sees
/// P's object first.
fn legs_are_free(scene: &Snapshot, c: &Candidate) -> bool {
    let rig = scene.pose.position;
    let to_bounce = c.bounce - rig;
    let d = to_bounce.length();
    let first = scene.cast(&Ray::new(rig, to_bounce), d + 0.01);
    if !first.is_some_and(|h| h.object == c.mirror && h.t > d - 0.01) {
        return false;
    }
    // Start a millimetre off the mirror, on the rig's side, so the mirror itself is not hit.
    let start = c.bounce + (rig - c.bounce).normalize() * 1e-3;
    let to_patch = c.patch.at - start;
    let second = scene.cast(&Ray::new(start, to_patch), to_patch.length() + 0.01);
    second.is_some_and(|h| h.object == c.patch.object)
}
