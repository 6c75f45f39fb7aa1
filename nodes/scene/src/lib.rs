//! Procedural indoor scenes for the radar and camera simulators.
//!
//! A *building seed* determines a building: a corridor with rooms on both sides, doorways,
//! furniture, in about half of them a staircase, and people walking, plus the path the
//! sensor rig walks. Training and test splits use disjoint seeds, so test buildings are never
//! seen in training.
//! [`Building::snapshot`] gives the scene at one frame: the same (seed, frame) always gives
//! the same snapshot, in any process.
//!
//! Frames: the world has z up. The sensor frame has x right, y forward, z up; the radar and
//! the camera share it (the camera is mounted with the radar).

#![warn(missing_docs)]

mod building;
mod bvh;
mod geometry;
mod light;

pub use building::{Building, BuildingParams};
pub use bvh::Bvh;
pub use geometry::{Aabb, Hit, Ray};
pub use glam::Vec3;
pub use light::{Light, LightKind};

/// What a surface is made of, for both simulators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Linear RGB albedo in [0, 1].
    pub albedo: [f32; 3],
    /// Radar backscatter strength of a rough surface at normal incidence (σ⁰, linear).
    pub diffuse: f32,
    /// Mirror-like radar reflection at normal incidence; smooth walls are mostly specular,
    /// so they return little energy when seen off-normal.
    pub specular: f32,
    /// Exponent of the specular lobe (cos^n of the incidence angle).
    pub shininess: f32,
}

/// What a box is; it decides the material the box is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A corridor, room, partition or end wall.
    Wall,
    /// The floor slab (z = 0 is its top).
    Floor,
    /// The ceiling slab.
    Ceiling,
    /// A piece of furniture, in a room or against a corridor wall.
    Furniture,
    /// A step of the staircase that about half the buildings have at the corridor's far end.
    Stair,
    /// A walking person: the only kind that moves.
    Person,
}

/// One box in the scene, with the velocity it moves at (people).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// The box in world coordinates, m.
    pub aabb: Aabb,
    /// What the box is.
    pub kind: Kind,
    /// How it reflects light and radar.
    pub material: Material,
    /// World-frame velocity, m/s (zero for everything but people).
    pub velocity: Vec3,
}

/// Position and heading of the sensor rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Sensor position in world coordinates, m.
    pub position: Vec3,
    /// Heading in radians, counter-clockwise from the world x axis.
    pub yaw: f32,
    /// World-frame velocity of the rig, m/s.
    pub velocity: Vec3,
}

impl Pose {
    /// Sensor-frame axes in world coordinates: (right, forward, up).
    pub fn axes(&self) -> (Vec3, Vec3, Vec3) {
        let (s, c) = self.yaw.sin_cos();
        let forward = Vec3::new(c, s, 0.0);
        let right = Vec3::new(s, -c, 0.0);
        (right, forward, Vec3::Z)
    }

    /// A sensor-frame direction in world coordinates.
    pub fn to_world(&self, d: Vec3) -> Vec3 {
        let (r, f, u) = self.axes();
        r * d.x + f * d.y + u * d.z
    }

    /// A world direction in sensor coordinates.
    pub fn to_sensor(&self, d: Vec3) -> Vec3 {
        let (r, f, u) = self.axes();
        Vec3::new(d.dot(r), d.dot(f), d.dot(u))
    }
}

/// The scene at one instant, as seen from the rig.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Seed of the building this snapshot is of.
    pub building: u64,
    /// Frame index the snapshot was taken at.
    pub frame: u64,
    /// Time of the frame, s since the walk began (`frame / fps`).
    pub time_s: f64,
    /// The rig's pose at that time.
    pub pose: Pose,
    /// Objects near the rig (farther ones cannot be seen within `horizon`).
    pub objects: Vec<Object>,
    /// Distance from the rig beyond which objects were left out, m.
    pub horizon: f32,
    /// The lights whose rooms lie within the horizon, as they shine at `time_s`.
    pub lights: Vec<Light>,
    bvh: Bvh,
}

impl Snapshot {
    /// The scene `building` at `frame` (`time_s`), with `objects` already near `pose`; builds the
    /// ray-casting hierarchy over their boxes. It has no lights until [`with_lights`](Self::with_lights).
    pub fn new(
        building: u64,
        frame: u64,
        time_s: f64,
        pose: Pose,
        objects: Vec<Object>,
        horizon: f32,
    ) -> Snapshot {
        let boxes: Vec<Aabb> = objects.iter().map(|o| o.aabb).collect();
        let bvh = Bvh::build(&boxes);
        Snapshot {
            building,
            frame,
            time_s,
            pose,
            objects,
            horizon,
            lights: vec![],
            bvh,
        }
    }

    /// The same snapshot lit by `lights`.
    pub fn with_lights(self, lights: Vec<Light>) -> Snapshot {
        Snapshot { lights, ..self }
    }

    /// The nearest hit of a world-space ray within `max_t`.
    pub fn cast(&self, ray: &Ray, max_t: f32) -> Option<Hit> {
        self.bvh
            .cast(ray, max_t)
            .map(|(t, normal, object)| Hit { t, normal, object })
    }
}
