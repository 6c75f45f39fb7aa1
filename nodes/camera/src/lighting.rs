//! The light a frame is rendered by: the building's lights in range plus the rig's
//! headlamp, how they light surfaces, what they scatter into the camera from smoke, and
//! what the camera sees of the sources themselves.
//!
//! - Light reaching a point through smoke is attenuated by the episode's nominal
//!   extinction over the light's distance, `exp(−β·d)`: one exponential per light instead
//!   of a second march through the field, which the camera path alone gets.
//! - Direct light is summed over the lights within [`DIRECT_RANGE`] of the point (beyond
//!   it, a light's inverse-square share is below its fill).
//! - Interreflection fills each room evenly with a share of its lights ([`FILL`]),
//!   attenuated over each light's distance to the rig, and summed once per room per frame.

use crate::smoke::phase;
use gradeflow_scene::{Aabb, Kind, Light, LightKind, Snapshot, Vec3};

/// The rig's headlamp: a cool-white LED spot 10 cm above the camera, tilted 5° down,
/// with a 20° core, fading to a spill of 10 % by 40° off axis.
const HEADLAMP_INTENSITY: [f32; 3] = [1.6, 1.6, 1.7];
/// Interreflection fill: each light lights its whole room this much more, unshadowed
/// (also standing in for multiple scattering in smoke).
pub const FILL: f32 = 0.04;
/// Direct light is computed from lights closer than this, m.
pub const DIRECT_RANGE: f32 = 6.0;

#[derive(Clone)]
struct Source {
    position: Vec3,
    intensity: [f32; 3],
    /// The space it lights; `None` lights everything (the headlamp, which moves with the
    /// camera, so whatever the camera sees it lights).
    region: Option<Aabb>,
    /// Spot axis and the cosines of its outer and inner cone.
    spot: Option<(Vec3, f32, f32)>,
}

fn inside(region: &Aabb, p: Vec3) -> bool {
    p.cmpge(region.min).all() && p.cmple(region.max).all()
}

impl Source {
    fn reaches(&self, p: Vec3) -> bool {
        self.region.is_none_or(|r| inside(&r, p))
    }

    /// Intensity towards `dir` (unit, from the source).
    fn towards(&self, dir: Vec3) -> [f32; 3] {
        match self.spot {
            None => self.intensity,
            Some((axis, outer, inner)) => {
                let t = ((axis.dot(dir) - outer) / (inner - outer)).clamp(0.0, 1.0);
                let cone = 0.1 + 0.9 * t * t * (3.0 - 2.0 * t);
                self.intensity.map(|c| c * cone)
            }
        }
    }
}

/// One room's interreflected light, in clear air and through the frame's smoke.
#[derive(Clone)]
struct Fill {
    region: Aabb,
    clear: [f32; 3],
    smoky: [f32; 3],
}

/// The lights of one frame.
pub struct Lighting {
    beta: f32,
    sources: Vec<Source>,
    fills: Vec<Fill>,
    emitters: Vec<Light>,
}

fn add(acc: &mut [f32; 3], c: [f32; 3], w: f32) {
    for (a, c) in acc.iter_mut().zip(c) {
        *a += c * w;
    }
}

impl Lighting {
    /// The scene's lights and the headlamp on the rig, in smoke of nominal extinction `beta`.
    pub fn new(scene: &Snapshot, beta: f32) -> Lighting {
        let pose = &scene.pose;
        let (_, forward, up) = pose.axes();
        let axis = (forward - up * 0.087).normalize();
        let mut sources = vec![Source {
            position: pose.position + up * 0.1,
            intensity: HEADLAMP_INTENSITY,
            region: None,
            spot: Some((axis, 40f32.to_radians().cos(), 20f32.to_radians().cos())),
        }];
        let mut fills: Vec<Fill> = vec![];
        for l in &scene.lights {
            let through = (-beta * (l.position - pose.position).length()).exp();
            let fill = match fills.iter_mut().find(|f| f.region == l.region) {
                Some(f) => f,
                None => {
                    fills.push(Fill {
                        region: l.region,
                        clear: [0.0; 3],
                        smoky: [0.0; 3],
                    });
                    fills.last_mut().expect("just pushed")
                }
            };
            add(&mut fill.clear, l.intensity, FILL);
            add(&mut fill.smoky, l.intensity, FILL * through);
            if (l.position - pose.position).length() < scene.horizon + DIRECT_RANGE {
                sources.push(Source {
                    position: l.position,
                    intensity: l.intensity,
                    region: Some(l.region),
                    spot: None,
                });
            }
        }
        Lighting {
            beta,
            sources,
            fills,
            emitters: scene.lights.clone(),
        }
    }

    /// The lights that can reach points within `bounds` (a tile's surfaces, a march's
    /// segment): those whose room overlaps it, direct light only from those within
    /// [`DIRECT_RANGE`] of it. Shading a tile with these gives what all the lights give.
    pub fn near(&self, bounds: &Aabb) -> Lighting {
        let overlaps = |r: &Aabb| r.min.cmple(bounds.max).all() && r.max.cmpge(bounds.min).all();
        let within = |p: Vec3, range: f32| bounds.distance(p) <= range;
        Lighting {
            beta: self.beta,
            sources: self
                .sources
                .iter()
                .filter(|s| s.region.is_none_or(|r| overlaps(&r)))
                .filter(|s| within(s.position, DIRECT_RANGE))
                .cloned()
                .collect(),
            fills: self
                .fills
                .iter()
                .filter(|f| overlaps(&f.region))
                .cloned()
                .collect(),
            emitters: self
                .emitters
                .iter()
                .filter(|l| within(l.position, 0.5))
                .copied()
                .collect(),
        }
    }

    /// Radiance per unit albedo leaving a diffuse surface at `p` with normal `n` (Lambert:
    /// `I·cos θ / (π d²)`, plus the room's fill), in clear air and through the smoke, in one
    /// pass over the lights.
    pub fn surface(&self, p: Vec3, n: Vec3) -> ([f32; 3], [f32; 3]) {
        let (mut clear, mut smoky) = ([0.0; 3], [0.0; 3]);
        for f in self.fills.iter().filter(|f| inside(&f.region, p)) {
            add(&mut clear, f.clear, 1.0);
            add(&mut smoky, f.smoky, 1.0);
        }
        for s in &self.sources {
            let to = s.position - p;
            let d2 = to.length_squared().max(0.01);
            if d2 > DIRECT_RANGE * DIRECT_RANGE || !s.reaches(p) {
                continue;
            }
            let d = d2.sqrt();
            let cos = n.dot(to) / d;
            if cos <= 0.0 {
                continue;
            }
            let direct = cos / (std::f32::consts::PI * d2);
            let light = s.towards(-to / d);
            add(&mut clear, light, direct);
            let through = if self.beta > 0.0 {
                (-self.beta * d).exp()
            } else {
                1.0
            };
            add(&mut smoky, light, direct * through);
        }
        (clear, smoky)
    }

    /// Radiance scattered towards the camera at `p` per unit scattering coefficient, where
    /// `to_camera` is the unit direction from `p` to the camera (single scattering with the
    /// Henyey–Greenstein phase function, plus the room's fill scattered isotropically).
    pub fn inscatter(&self, p: Vec3, to_camera: Vec3) -> [f32; 3] {
        let mut out = [0.0; 3];
        for f in self.fills.iter().filter(|f| inside(&f.region, p)) {
            add(&mut out, f.smoky, 1.0 / (4.0 * std::f32::consts::PI));
        }
        for s in &self.sources {
            let from = p - s.position;
            let d2 = from.length_squared().max(0.01);
            if d2 > DIRECT_RANGE * DIRECT_RANGE || !s.reaches(p) {
                continue;
            }
            let d = d2.sqrt();
            let travel = from / d;
            let through = (-self.beta * d).exp();
            add(
                &mut out,
                s.towards(travel),
                phase(travel.dot(to_camera)) / d2 * through,
            );
        }
        out
    }

    /// Radiance the camera sees of a light source itself at a surface point `p` of `kind`:
    /// a ceiling fixture's 0.6 m panel, an exit sign's 0.3 × 0.15 m face, the glowing floor
    /// round a fire; zero elsewhere.
    pub fn emission(&self, p: Vec3, kind: Kind) -> [f32; 3] {
        for l in &self.emitters {
            let d = p - l.position;
            let lit = match l.kind {
                LightKind::Ceiling => kind == Kind::Ceiling && d.x.abs() < 0.3 && d.y.abs() < 0.3,
                LightKind::Emergency => d.z.abs() < 0.08 && (d.x.abs().max(d.y.abs())) < 0.15,
                LightKind::Fire => kind == Kind::Floor && d.truncate().length() < 0.35,
            };
            if lit {
                let glow = if l.kind == LightKind::Ceiling {
                    1.2
                } else {
                    2.0
                };
                return l.intensity.map(|c| c * glow);
            }
        }
        [0.0; 3]
    }

    /// Light the fire's flames emit into the medium at `p`, radiance per metre of path: a
    /// 0.35 m ball of flame above the fire's position.
    pub fn flame(&self, p: Vec3) -> [f32; 3] {
        let mut out = [0.0; 3];
        for l in self.emitters.iter().filter(|l| l.kind == LightKind::Fire) {
            let r = (p - l.position).length();
            if r < 0.35 {
                add(&mut out, l.intensity, 3.0 * (1.0 - r / 0.35));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gradeflow_scene::Building;

    #[test]
    fn light_falls_off_with_distance_and_smoke() {
        // The headlamp alone: surfaces facing the rig along its beam.
        let scene = Building::generate(1)
            .snapshot(30, 10.0, 12.0)
            .with_lights(vec![]);
        let (_, forward, _) = scene.pose.axes();
        let p = scene.pose.position;
        let at = |d: f32, beta: f32| {
            Lighting::new(&scene, beta)
                .surface(p + forward * d, -forward)
                .1[1]
        };
        assert!(at(1.0, 0.0) > at(2.0, 0.0) && at(2.0, 0.0) > at(4.0, 0.0));
        assert!(at(2.0, 1.0) < 0.5 * at(2.0, 0.0));
    }

    #[test]
    fn the_headlamps_backscatter_veil_saturates_within_about_one_over_beta() {
        // ∫ σ_s·L_in·T² ds along the axis, in a homogeneous medium: the veil builds up close
        // to the camera and stops growing after a few 1/β, whatever lies beyond.
        let scene = Building::generate(1)
            .snapshot(30, 10.0, 12.0)
            .with_lights(vec![]);
        let beta = 2.0;
        let lighting = Lighting::new(&scene, beta);
        let (_, forward, _) = scene.pose.axes();
        let p = scene.pose.position;
        let veil = |to: f32| {
            let n = 2000;
            let ds = to / n as f32;
            (0..n)
                .map(|i| {
                    let s = (i as f32 + 0.5) * ds;
                    let l = lighting.inscatter(p + forward * s, -forward)[1];
                    0.9 * beta * l * (-beta * s).exp() * ds
                })
                .sum::<f32>()
        };
        let (near, far) = (veil(1.5), veil(8.0));
        assert!(far > 0.0 && near > 0.9 * far, "{near} of {far}");
    }
}
