//! The building's light sources, which the camera simulator renders surfaces and smoke by.
//!
//! The scene has no shadow rays: each light lights only the room or corridor it hangs in
//! (its [`region`](Light::region)), since walls are what would stop it. Furniture and people
//! cast no shadows, a simplification the camera's soft indoor lighting hides well.

use crate::Aabb;
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// What a light is: it decides colour, strength and behaviour over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightKind {
    /// A ceiling fixture (fluorescent or LED panel): warm white, the main indoor light.
    Ceiling,
    /// An emergency exit sign: dim green, on even when the power is out.
    Emergency,
    /// The fire the smoke comes from: orange, near the floor, flickering.
    Fire,
}

/// A point light in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// What it is.
    pub kind: LightKind,
    /// Where it is, m.
    pub position: Vec3,
    /// Radiant intensity, linear RGB: a white surface 1 m away, facing it, in clear air
    /// reflects radiance `intensity / π` (inverse-square fall-off beyond).
    pub intensity: [f32; 3],
    /// The room or corridor it lights (interior, grown by a few centimetres so the walls'
    /// inner faces are inside).
    pub region: Aabb,
}

impl Light {
    /// Whether `p` is lit by this light (inside its region).
    pub fn lights(&self, p: Vec3) -> bool {
        p.cmpge(self.region.min).all() && p.cmple(self.region.max).all()
    }

    /// The light at scene time `t_s`: fire flickers (two incommensurate tones of ±20 % and
    /// ±10 %, a few hertz), everything else is steady.
    pub fn at_time(&self, t_s: f64) -> Light {
        if self.kind != LightKind::Fire {
            return *self;
        }
        let phase = (self.position.x * 7.1 + self.position.y * 3.3) as f64;
        let flicker = 1.0
            + 0.2 * (t_s * 11.0 + phase).sin() as f32
            + 0.1 * (t_s * 27.3 + 2.0 * phase).sin() as f32;
        Light {
            intensity: self.intensity.map(|c| c * flicker),
            ..*self
        }
    }
}

/// A room or corridor interior, as the building generator lays it out.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Space {
    pub interior: Aabb,
    pub is_corridor: bool,
}

/// Ceiling fixtures every 2.5–3.5 m along the corridor and one per room; exit signs over
/// both corridor ends; in 60 % of buildings a fire in one room. A quarter of the buildings
/// have lost power (only exit signs and fire), and each remaining fixture is out with
/// probability 0.15, so some rooms are dark. Drawn from their own stream of the seed, so
/// the geometry does not depend on them.
pub(crate) fn generate(seed: u64, spaces: &[Space], ceiling: f32) -> Vec<Light> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x4C49_4748_5453_0001);
    let powered = rng.random_bool(0.75);
    let warm = [1.0, 0.93, 0.8];
    let grow = |b: Aabb| Aabb::new(b.min - Vec3::splat(0.1), b.max + Vec3::splat(0.1));
    let mut lights = vec![];
    for space in spaces {
        let b = space.interior;
        let region = grow(b);
        let z = ceiling - 0.05;
        let fixtures: Vec<Vec3> = if space.is_corridor {
            let spacing = rng.random_range(2.5..=3.5);
            let n = ((b.max.x - b.min.x) / spacing).floor().max(1.0) as usize;
            (0..n)
                .map(|i| Vec3::new(b.min.x + spacing * (i as f32 + 0.5), 0.0, z))
                .collect()
        } else {
            let c = b.center();
            vec![Vec3::new(c.x, c.y, z)]
        };
        for position in fixtures {
            let on = rng.random_bool(0.85);
            if powered && on {
                let strength = rng.random_range(2.0..=4.0);
                lights.push(Light {
                    kind: LightKind::Ceiling,
                    position,
                    intensity: warm.map(|c| c * strength),
                    region,
                });
            }
        }
        if space.is_corridor {
            for x in [b.min.x + 0.1, b.max.x - 0.1] {
                lights.push(Light {
                    kind: LightKind::Emergency,
                    position: Vec3::new(x, 0.0, ceiling - 0.3),
                    intensity: [0.02, 0.25, 0.06],
                    region,
                });
            }
        }
    }
    let rooms: Vec<&Space> = spaces.iter().filter(|s| !s.is_corridor).collect();
    if !rooms.is_empty() && rng.random_bool(0.6) {
        let room = rooms[rng.random_range(0..rooms.len())].interior;
        let at = |lo: f32, hi: f32, rng: &mut Pcg64Mcg| {
            let m = 0.3f32.min((hi - lo) / 2.0);
            rng.random_range(lo + m..=hi - m)
        };
        let position = Vec3::new(
            at(room.min.x, room.max.x, &mut rng),
            at(room.min.y, room.max.y, &mut rng),
            0.3,
        );
        lights.push(Light {
            kind: LightKind::Fire,
            position,
            intensity: [6.0, 2.4, 0.6],
            region: grow(room),
        });
    }
    lights
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spaces() -> Vec<Space> {
        vec![
            Space {
                interior: Aabb::new(Vec3::new(0.0, -1.0, 0.0), Vec3::new(20.0, 1.0, 3.0)),
                is_corridor: true,
            },
            Space {
                interior: Aabb::new(Vec3::new(0.0, 1.1, 0.0), Vec3::new(4.0, 5.0, 3.0)),
                is_corridor: false,
            },
        ]
    }

    #[test]
    fn a_light_lights_its_own_space_only() {
        let lights = generate(3, &spaces(), 3.0);
        let corridor = lights
            .iter()
            .find(|l| l.kind == LightKind::Emergency)
            .expect("exit signs are always there");
        assert!(corridor.lights(Vec3::new(5.0, 0.0, 1.0)));
        assert!(
            !corridor.lights(Vec3::new(2.0, 3.0, 1.0)),
            "the room behind the wall"
        );
    }

    #[test]
    fn some_buildings_are_dark_and_some_burn() {
        let draws: Vec<Vec<Light>> = (0..200).map(|s| generate(s, &spaces(), 3.0)).collect();
        let count = |kind| {
            draws
                .iter()
                .filter(|l| l.iter().any(|l| l.kind == kind))
                .count()
        };
        let (lit, burning) = (count(LightKind::Ceiling), count(LightKind::Fire));
        assert!((110..=180).contains(&lit), "{lit} of 200 lit");
        assert!((90..=150).contains(&burning), "{burning} of 200 burning");
        assert_eq!(
            draws[7],
            generate(7, &spaces(), 3.0),
            "deterministic per seed"
        );
    }

    #[test]
    fn fire_flickers_and_ceiling_lights_do_not() {
        let fire = Light {
            kind: LightKind::Fire,
            position: Vec3::new(1.0, 2.0, 0.3),
            intensity: [6.0, 2.4, 0.6],
            region: Aabb::new(Vec3::ZERO, Vec3::ONE),
        };
        let a = fire.at_time(0.0).intensity[0];
        let b = fire.at_time(0.13).intensity[0];
        assert!((a - b).abs() > 0.05 && a > 3.6 && a < 8.4);
        let ceiling = Light {
            kind: LightKind::Ceiling,
            ..fire
        };
        assert_eq!(ceiling.at_time(0.13), ceiling);
    }
}
