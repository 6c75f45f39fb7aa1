//! Building generation from a seed: a corridor along world x with rooms on both sides,
//! doorways, furniture, in about half the buildings a staircase at one end, people walking,
//! light sources, and the rig's walk.

use crate::geometry::Aabb;
use crate::light::{self, Light, Space};
use crate::{Kind, Material, Object, Pose, Snapshot};
use glam::Vec3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Ranges the generator draws from.
#[derive(Debug, Clone)]
pub struct BuildingParams {
    /// Corridor length along world x, m (min, max).
    pub corridor_length: (f32, f32),
    /// Corridor width, m (min, max).
    pub corridor_width: (f32, f32),
    /// Ceiling height, m (min, max).
    pub ceiling: (f32, f32),
    /// Room width along the corridor, m (min, max).
    pub room_width: (f32, f32),
    /// Room depth away from the corridor, m (min, max).
    pub room_depth: (f32, f32),
    /// People walking in the building (min, max, inclusive).
    pub people: (u32, u32),
    /// Rig walking speed in m/s.
    pub walk_speed: f32,
    /// Rig (sensor) height above the floor.
    pub rig_height: f32,
}

impl Default for BuildingParams {
    fn default() -> Self {
        BuildingParams {
            corridor_length: (14.0, 30.0),
            corridor_width: (1.8, 3.2),
            ceiling: (2.6, 3.4),
            room_width: (3.0, 6.0),
            room_depth: (3.0, 6.0),
            people: (0, 4),
            walk_speed: 0.8,
            rig_height: 1.0,
        }
    }
}

const WALL: f32 = 0.15;
const DOOR: f32 = 1.0;
const PERSON: Vec3 = Vec3::new(0.45, 0.3, 1.75);

#[derive(Debug, Clone)]
struct Walker {
    /// Box at the start of the path (feet at z = 0).
    start: Aabb,
    /// Direction and length of the back-and-forth walk.
    path: Vec3,
    speed: f32,
    phase: f32,
    material: Material,
}

impl Walker {
    /// Box and velocity at time `t` (ping-pong along the path).
    fn at(&self, t: f32) -> (Aabb, Vec3) {
        let len = self.path.length().max(1e-3);
        let period = 2.0 * len / self.speed;
        let s = (t / period + self.phase).fract() * 2.0;
        let (frac, sign) = if s < 1.0 { (s, 1.0) } else { (2.0 - s, -1.0) };
        let velocity = self.path / len * self.speed * sign;
        (self.start.translated(self.path * frac), velocity)
    }
}

/// A generated building: static geometry, people, and the rig's route.
#[derive(Debug, Clone)]
pub struct Building {
    /// The seed the building was generated from.
    pub seed: u64,
    /// Static geometry (walls, floor, ceiling, furniture, stairs); people are added per
    /// [`snapshot`](Self::snapshot).
    pub objects: Vec<Object>,
    /// Light sources ([`Light`]): ceiling fixtures, exit signs, in some buildings a fire.
    pub lights: Vec<Light>,
    walkers: Vec<Walker>,
    /// Rig route: waypoints on the floor plan with a look-around yaw offset.
    route: Vec<(Vec3, f32)>,
    params: BuildingParams,
}

fn uniform(rng: &mut Pcg64Mcg, (lo, hi): (f32, f32)) -> f32 {
    rng.random_range(lo..=hi)
}

fn material(rng: &mut Pcg64Mcg, kind: Kind) -> Material {
    let tint = |rng: &mut Pcg64Mcg, base: [f32; 3], spread: f32| {
        base.map(|c| (c + rng.random_range(-spread..=spread)).clamp(0.02, 0.98))
    };
    match kind {
        // Painted drywall and concrete: smooth, mostly specular for radar.
        Kind::Wall => Material {
            albedo: tint(rng, [0.75, 0.73, 0.68], 0.15),
            diffuse: 0.02,
            specular: 0.6,
            shininess: 40.0,
        },
        Kind::Floor => Material {
            albedo: tint(rng, [0.45, 0.38, 0.30], 0.15),
            diffuse: 0.03,
            specular: 0.4,
            shininess: 30.0,
        },
        Kind::Ceiling => Material {
            albedo: tint(rng, [0.9, 0.9, 0.88], 0.05),
            diffuse: 0.02,
            specular: 0.3,
            shininess: 30.0,
        },
        // Wood, metal and fabric furniture: rough, with corners and edges.
        Kind::Furniture => {
            let metal = rng.random_bool(0.3);
            Material {
                albedo: tint(rng, [0.5, 0.4, 0.3], 0.3),
                diffuse: if metal { 0.3 } else { 0.08 },
                specular: if metal { 0.9 } else { 0.3 },
                shininess: if metal { 60.0 } else { 15.0 },
            }
        }
        Kind::Stair => Material {
            albedo: tint(rng, [0.55, 0.55, 0.55], 0.1),
            diffuse: 0.06,
            specular: 0.4,
            shininess: 20.0,
        },
        Kind::Person => Material {
            albedo: tint(rng, [0.5, 0.35, 0.3], 0.3),
            diffuse: 0.2,
            specular: 0.2,
            shininess: 5.0,
        },
    }
}

fn push(objects: &mut Vec<Object>, rng: &mut Pcg64Mcg, kind: Kind, a: Vec3, b: Vec3) {
    objects.push(Object {
        aabb: Aabb::new(a, b),
        kind,
        material: material(rng, kind),
        velocity: Vec3::ZERO,
    });
}

/// A wall along x at `y` from `x0` to `x1`, with doorway gaps centred at `doors`.
fn wall_x(
    objects: &mut Vec<Object>,
    rng: &mut Pcg64Mcg,
    y: f32,
    x0: f32,
    x1: f32,
    h: f32,
    doors: &[f32],
) {
    let mut start = x0;
    for &d in doors {
        let (a, b) = (d - DOOR / 2.0, d + DOOR / 2.0);
        if a > start {
            push(
                objects,
                rng,
                Kind::Wall,
                Vec3::new(start, y - WALL / 2.0, 0.0),
                Vec3::new(a, y + WALL / 2.0, h),
            );
        }
        // Lintel above the doorway.
        push(
            objects,
            rng,
            Kind::Wall,
            Vec3::new(a, y - WALL / 2.0, 2.1),
            Vec3::new(b, y + WALL / 2.0, h),
        );
        start = b;
    }
    if x1 > start {
        push(
            objects,
            rng,
            Kind::Wall,
            Vec3::new(start, y - WALL / 2.0, 0.0),
            Vec3::new(x1, y + WALL / 2.0, h),
        );
    }
}

/// A piece of furniture of a random type standing on the floor inside `area` (x0,y0,x1,y1).
fn furniture(objects: &mut Vec<Object>, rng: &mut Pcg64Mcg, area: (f32, f32, f32, f32)) {
    // (width, depth, height) ranges of tables, shelves, chairs, sofas, cabinets.
    let kinds = [
        ((1.2, 2.0), (0.7, 1.0), (0.72, 0.78)),
        ((0.8, 1.8), (0.3, 0.45), (1.6, 2.1)),
        ((0.45, 0.55), (0.45, 0.55), (0.8, 1.0)),
        ((1.6, 2.2), (0.8, 0.95), (0.75, 0.9)),
        ((0.5, 1.0), (0.4, 0.6), (0.9, 1.3)),
    ];
    let (w, d, h) = kinds[rng.random_range(0..kinds.len())];
    let (w, d, h) = (uniform(rng, w), uniform(rng, d), uniform(rng, h));
    let (w, d) = if rng.random_bool(0.5) { (w, d) } else { (d, w) };
    let (x0, y0, x1, y1) = area;
    if x1 - x0 < w + 0.2 || y1 - y0 < d + 0.2 {
        return;
    }
    let x = rng.random_range(x0 + 0.1..=x1 - w - 0.1);
    let y = rng.random_range(y0 + 0.1..=y1 - d - 0.1);
    push(
        objects,
        rng,
        Kind::Furniture,
        Vec3::new(x, y, 0.0),
        Vec3::new(x + w, y + d, h),
    );
}

impl Building {
    /// The building of `seed` with the default [`BuildingParams`].
    pub fn generate(seed: u64) -> Building {
        Building::generate_with(seed, BuildingParams::default())
    }

    /// The building of `seed` drawn from `params`'s ranges; the same (seed, params) always gives
    /// the same building.
    pub fn generate_with(seed: u64, params: BuildingParams) -> Building {
        let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15);
        let p = &params;
        let length = uniform(&mut rng, p.corridor_length);
        let half = uniform(&mut rng, p.corridor_width) / 2.0;
        let h = uniform(&mut rng, p.ceiling);
        let mut objects = vec![];
        let mut spaces = vec![Space {
            interior: Aabb::new(
                Vec3::new(0.0, -half + WALL / 2.0, 0.0),
                Vec3::new(length, half - WALL / 2.0, h),
            ),
            is_corridor: true,
        }];

        // Rooms along both corridor walls, each with a doorway.
        let mut sides: [Vec<(f32, f32, f32)>; 2] = [vec![], vec![]];
        for rooms in sides.iter_mut() {
            let mut x = 0.0;
            while x < length - 2.0 {
                let w = uniform(&mut rng, p.room_width).min(length - x);
                let depth = uniform(&mut rng, p.room_depth);
                rooms.push((x, x + w, depth));
                x += w;
            }
        }
        let depth_max = sides.iter().flatten().map(|r| r.2).fold(0.0, f32::max);
        for (side, rooms) in sides.iter().enumerate() {
            let sign = if side == 0 { 1.0 } else { -1.0 };
            let doors: Vec<f32> = rooms
                .iter()
                .map(|&(a, b, _)| rng.random_range(a + 0.8..=(b - 0.8).max(a + 0.8)))
                .collect();
            wall_x(&mut objects, &mut rng, sign * half, 0.0, length, h, &doors);
            for &(a, b, depth) in rooms {
                let far = sign * (half + depth);
                let (near_y, far_y) = (sign * (half + WALL / 2.0), far - sign * WALL / 2.0);
                spaces.push(Space {
                    interior: Aabb::new(
                        Vec3::new(a + WALL / 2.0, near_y, 0.0),
                        Vec3::new(b - WALL / 2.0, far_y, h),
                    ),
                    is_corridor: false,
                });
                wall_x(&mut objects, &mut rng, far, a, b, h, &[]);
                // Partition walls between rooms (along y).
                push(
                    &mut objects,
                    &mut rng,
                    Kind::Wall,
                    Vec3::new(b - WALL / 2.0, sign * half, 0.0),
                    Vec3::new(b + WALL / 2.0, far, h),
                );
                let (y0, y1) = if sign > 0.0 {
                    (half + WALL, far - WALL)
                } else {
                    (far + WALL, -half - WALL)
                };
                for _ in 0..rng.random_range(1..=4) {
                    furniture(&mut objects, &mut rng, (a + WALL, y0, b - WALL, y1));
                }
            }
        }
        // End walls, floor and ceiling spanning the whole plan.
        let span = half + depth_max + WALL;
        push(
            &mut objects,
            &mut rng,
            Kind::Wall,
            Vec3::new(-WALL, -span, 0.0),
            Vec3::new(0.0, span, h),
        );
        push(
            &mut objects,
            &mut rng,
            Kind::Wall,
            Vec3::new(length, -span, 0.0),
            Vec3::new(length + WALL, span, h),
        );
        push(
            &mut objects,
            &mut rng,
            Kind::Floor,
            Vec3::new(-WALL, -span, -0.2),
            Vec3::new(length + WALL, span, 0.0),
        );
        push(
            &mut objects,
            &mut rng,
            Kind::Ceiling,
            Vec3::new(-WALL, -span, h),
            Vec3::new(length + WALL, span, h + 0.2),
        );

        // A staircase rising along the corridor at its far end, in half the buildings.
        let mut walk_end = length - 0.8;
        if rng.random_bool(0.5) {
            let steps = rng.random_range(5..=10);
            let (run, rise) = (0.28, 0.17);
            let x_end = length - 0.2;
            walk_end = x_end - run * steps as f32 - 0.8;
            let (ya, yb) = if rng.random_bool(0.5) {
                (0.0, half - 0.05)
            } else {
                (-half + 0.05, 0.0)
            };
            for i in 0..steps {
                let x0 = x_end - run * (steps - i) as f32;
                push(
                    &mut objects,
                    &mut rng,
                    Kind::Stair,
                    Vec3::new(x0, ya, 0.0),
                    Vec3::new(x_end, yb, rise * (i + 1) as f32),
                );
            }
        }
        // Furniture in the corridor, against its walls.
        for _ in 0..rng.random_range(0..=3) {
            let x = rng.random_range(1.0..=length - 2.0);
            let y = if rng.random_bool(0.5) {
                half - WALL / 2.0 - 0.45
            } else {
                -half + WALL / 2.0
            };
            push(
                &mut objects,
                &mut rng,
                Kind::Furniture,
                Vec3::new(x, y, 0.0),
                Vec3::new(x + 1.0, y + 0.45, 1.0),
            );
        }

        // People walking back and forth along the corridor.
        let n_people = rng.random_range(p.people.0..=p.people.1);
        let walkers = (0..n_people)
            .map(|_| {
                let y = rng.random_range(-half + 0.4..=(half - 0.4 - PERSON.y).max(-half + 0.4));
                let x0 = rng.random_range(0.5..=length / 2.0);
                let len = rng.random_range(2.0..=(length - x0 - 1.0).max(2.0));
                Walker {
                    start: Aabb::new(Vec3::new(x0, y, 0.0), Vec3::new(x0, y, 0.0) + PERSON),
                    path: Vec3::new(len, 0.0, 0.0),
                    speed: rng.random_range(0.5..=1.3),
                    phase: rng.random(),
                    material: material(&mut rng, Kind::Person),
                }
            })
            .collect();

        // The rig walks the corridor centre line and glances into rooms now and then.
        let mut route = vec![];
        let mut x = 0.8;
        while x < walk_end {
            let glance = if rng.random_bool(0.3) {
                rng.random_range(-1.0..=1.0)
            } else {
                0.0
            };
            route.push((
                Vec3::new(x, rng.random_range(-0.3..=0.3) * half, p.rig_height),
                glance,
            ));
            x += rng.random_range(1.5..=3.0);
        }
        // Corridors are ≥ 14 m and stairs ≤ 3 m long, so the route has ≥ 2 distinct points.
        route.push((Vec3::new(walk_end, 0.0, p.rig_height), 0.0));

        Building {
            seed,
            objects,
            lights: light::generate(seed, &spaces, h),
            walkers,
            route,
            params,
        }
    }

    /// Pose of the rig at time `t`: walking the route there and back at the walk speed.
    pub fn pose(&self, t: f64) -> Pose {
        let segs: Vec<f32> = self
            .route
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).length())
            .collect();
        let total: f32 = segs.iter().sum::<f32>().max(1e-3);
        let speed = self.params.walk_speed;
        let s = ((t as f32 * speed) / total).rem_euclid(2.0);
        let (mut along, backwards) = if s < 1.0 {
            (s * total, false)
        } else {
            ((2.0 - s) * total, true)
        };
        for (i, len) in segs.iter().enumerate() {
            if along <= *len || i + 1 == segs.len() {
                let (a, ga) = self.route[i];
                let (b, gb) = self.route[i + 1];
                let f = (along / len.max(1e-3)).clamp(0.0, 1.0);
                let dir = (b - a).normalize_or_zero() * if backwards { -1.0 } else { 1.0 };
                let heading = dir.y.atan2(dir.x);
                // Look-around offsets ease in and out along each segment.
                let glance = (ga + (gb - ga) * f) * (std::f32::consts::PI * f).sin();
                return Pose {
                    position: a + (b - a) * f,
                    yaw: heading + glance,
                    velocity: dir * speed,
                };
            }
            along -= len;
        }
        unreachable!("route has at least two waypoints")
    }

    /// The scene at `frame`, sampled at `fps`, keeping objects within `horizon` metres.
    pub fn snapshot(&self, frame: u64, fps: f64, horizon: f32) -> Snapshot {
        let time_s = frame as f64 / fps;
        let pose = self.pose(time_s);
        let near = |b: &Aabb| b.distance(pose.position) <= horizon;
        let mut objects: Vec<Object> = self
            .objects
            .iter()
            .filter(|o| near(&o.aabb))
            .copied()
            .collect();
        for w in &self.walkers {
            let (aabb, velocity) = w.at(time_s as f32);
            if near(&aabb) && aabb.distance(pose.position) > 0.3 {
                objects.push(Object {
                    aabb,
                    kind: Kind::Person,
                    material: w.material,
                    velocity,
                });
            }
        }
        let lights = self
            .lights
            .iter()
            .filter(|l| near(&l.region))
            .map(|l| l.at_time(time_s))
            .collect();
        Snapshot::new(self.seed, frame, time_s, pose, objects, horizon).with_lights(lights)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Ray;

    #[test]
    fn same_seed_same_building_different_seed_different_building() {
        let a = Building::generate(7);
        let b = Building::generate(7);
        let c = Building::generate(8);
        assert_eq!(a.objects, b.objects);
        assert_ne!(a.objects, c.objects);
        assert_eq!(
            a.snapshot(123, 10.0, 12.0).objects,
            b.snapshot(123, 10.0, 12.0).objects
        );
    }

    #[test]
    fn rig_stays_inside_free_space_and_sees_walls() {
        for seed in 0..20 {
            let b = Building::generate(seed);
            for frame in (0..600).step_by(37) {
                let s = b.snapshot(frame, 10.0, 12.0);
                let p = s.pose.position;
                for o in &s.objects {
                    assert!(
                        o.aabb.distance(p) > 0.0 || o.kind == Kind::Person,
                        "seed {seed} frame {frame}: rig inside {:?}",
                        o.kind
                    );
                }
                // Looking forward and slightly down, the rig always hits something nearby
                // (a long corridor's end wall may lie beyond the horizon, the floor never).
                let ray = Ray::new(p, s.pose.to_world(Vec3::new(0.0, 1.0, -0.2)));
                assert!(
                    s.cast(&ray, s.horizon).is_some(),
                    "seed {seed} frame {frame}: nothing ahead"
                );
            }
        }
    }

    #[test]
    fn people_move_and_report_their_velocity() {
        let b = (0..50)
            .map(Building::generate)
            .find(|b| !b.walkers.is_empty())
            .unwrap();
        let w = &b.walkers[0];
        let (a0, v) = w.at(1.0);
        let (a1, _) = w.at(1.1);
        let moved = a1.center() - a0.center();
        assert!(v.length() > 0.4);
        assert!((moved / 0.1 - v).length() < 0.05 || moved.length() < 0.2);
    }
}
