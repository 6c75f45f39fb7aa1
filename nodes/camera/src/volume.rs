//! Ray marching through the smoke on a frustum-aligned grid ("froxels", as real-time
//! volumetric fog does it): one march per 8 × 8-pixel tile through exponentially spaced
//! depth slices, accumulating transmittance and in-scattered light front to back. Each
//! pixel then reads both at its surface's depth, interpolated between the four nearest
//! tiles and the two nearest slices. The field varies over tens of centimetres, so a tile
//! (≈ 25 cm at 4 m) resolves it, at 1/64 of the per-pixel cost.

use crate::Intrinsics;
use crate::lighting::Lighting;
use crate::smoke::Medium;
use gradeflow_scene::{Aabb, Pose, Vec3};

/// Pixels per tile side.
pub const TILE: usize = 8;
/// Depth slices between [`Z_NEAR`] and the far plane.
const SLICES: usize = 24;
/// The first slice starts here (m): the camera's own housing.
pub const Z_NEAR: f32 = 0.1;

/// The image's [`TILE`] × [`TILE`] tiles, row-major (edge tiles may be smaller).
pub struct Tiles {
    width: usize,
    height: usize,
    across: usize,
    down: usize,
}

impl Tiles {
    /// The tiles of an image of intrinsics `k`.
    pub fn of(k: &Intrinsics) -> Tiles {
        Tiles {
            width: k.width,
            height: k.height,
            across: k.width.div_ceil(TILE),
            down: k.height.div_ceil(TILE),
        }
    }

    /// How many tiles there are.
    pub fn len(&self) -> usize {
        self.across * self.down
    }

    /// Whether the image is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Each tile's pixel indices (row-major in the image), tile by tile.
    pub fn iter(&self) -> impl Iterator<Item = Vec<usize>> + '_ {
        let (width, height, across) = (self.width, self.height, self.across);
        (0..self.len()).map(move |t| {
            let (u0, v0) = ((t % across) * TILE, (t / across) * TILE);
            (v0..(v0 + TILE).min(height))
                .flat_map(|v| (u0..(u0 + TILE).min(width)).map(move |u| v * width + u))
                .collect()
        })
    }
}

/// Transmittance and in-scattered radiance from the camera to every slice boundary of every
/// tile.
pub struct Volume {
    tiles_x: usize,
    tiles_y: usize,
    log_range: f32,
    /// `[tile][boundary]` transmittance, boundary 0 at [`Z_NEAR`].
    transmittance: Vec<f32>,
    /// `[tile][boundary]` in-scattered (and flame-emitted) radiance, linear RGB.
    inscattered: Vec<[f32; 3]>,
}

fn boundary(k: usize, log_range: f32) -> f32 {
    Z_NEAR * (log_range * k as f32 / SLICES as f32).exp()
}

impl Volume {
    /// March `medium` lit by `lighting`, seen by a camera of intrinsics `k` at `pose`, in
    /// each tile out to its farthest surface's z-depth `tile_far` (nothing behind a tile's
    /// surfaces reaches the camera; the far plane is the largest of them).
    pub fn march(
        k: &Intrinsics,
        pose: &Pose,
        medium: &Medium,
        lighting: &Lighting,
        tile_far: &[f32],
    ) -> Volume {
        let grid = Tiles::of(k);
        let (tiles_x, tiles_y) = (grid.across, grid.down);
        let z_far = tile_far.iter().copied().fold(Z_NEAR * 2.0, f32::max);
        let log_range = (z_far / Z_NEAR).ln();
        let n = tiles_x * tiles_y * (SLICES + 1);
        let mut v = Volume {
            tiles_x,
            tiles_y,
            log_range,
            transmittance: vec![1.0; n],
            inscattered: vec![[0.0; 3]; n],
        };
        let albedo = medium.smoke().kind.albedo();
        let sensor_dir = |u: f32, w: f32| Vec3::new((u - k.cx) / k.fx, 1.0, -(w - k.cy) / k.fy);
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let tile = ty * tiles_x + tx;
                let far = tile_far[tile];
                let (u0, w0) = ((tx * TILE) as f32, (ty * TILE) as f32);
                let t = TILE as f32;
                // The lights that reach the tile's frustum out to its far surface.
                let mut bounds = Aabb::new(pose.position, pose.position);
                for (du, dw) in [(0.0, 0.0), (t, 0.0), (0.0, t), (t, t)] {
                    let corner = pose.position + pose.to_world(sensor_dir(u0 + du, w0 + dw)) * far;
                    bounds.min = bounds.min.min(corner);
                    bounds.max = bounds.max.max(corner);
                }
                let near = lighting.near(&bounds);
                let dir = pose.to_world(sensor_dir(u0 + t / 2.0, w0 + t / 2.0)); // advances in z-depth
                let to_camera = -dir.normalize();
                let stretch = dir.length();
                let base = tile * (SLICES + 1);
                let (mut t, mut s) = (1.0f32, [0.0f32; 3]);
                for slice in 0..SLICES {
                    let z0 = boundary(slice, log_range);
                    if z0 < far {
                        let z1 = boundary(slice + 1, log_range);
                        let p = pose.position + dir * (0.5 * (z0 + z1));
                        let ds = (z1 - z0) * stretch;
                        let sigma = medium.extinction(p);
                        let absorbed = 1.0 - (-sigma * ds).exp();
                        let flame = near.flame(p);
                        if sigma > 0.0 {
                            let light = near.inscatter(p, to_camera);
                            for c in 0..3 {
                                s[c] += t * albedo[c] * light[c] * absorbed;
                            }
                        }
                        for c in 0..3 {
                            s[c] += t * flame[c] * ds * (1.0 - 0.5 * absorbed);
                        }
                        t *= 1.0 - absorbed;
                    }
                    v.transmittance[base + slice + 1] = t;
                    v.inscattered[base + slice + 1] = s;
                }
            }
        }
        v
    }

    /// Transmittance and in-scattered radiance from the camera to z-depth `z` through
    /// pixel (u, v).
    pub fn sample(&self, u: usize, v: usize, z: f32) -> (f32, [f32; 3]) {
        let axis = |p: usize, n: usize| {
            let f = ((p as f32 + 0.5) / TILE as f32 - 0.5).clamp(0.0, (n - 1) as f32);
            let i = (f as usize).min(n.saturating_sub(2));
            (i, (f - i as f32).min(1.0), (i + 1).min(n - 1))
        };
        let (x0, fx, x1) = axis(u, self.tiles_x);
        let (y0, fy, y1) = axis(v, self.tiles_y);
        let kf = (SLICES as f32 * (z.max(Z_NEAR) / Z_NEAR).ln() / self.log_range)
            .clamp(0.0, SLICES as f32);
        let k0 = (kf as usize).min(SLICES - 1);
        let fk = kf - k0 as f32;
        let (mut t, mut s) = (0.0f32, [0.0f32; 3]);
        for (tile, w) in [
            (y0 * self.tiles_x + x0, (1.0 - fx) * (1.0 - fy)),
            (y0 * self.tiles_x + x1, fx * (1.0 - fy)),
            (y1 * self.tiles_x + x0, (1.0 - fx) * fy),
            (y1 * self.tiles_x + x1, fx * fy),
        ] {
            let i = tile * (SLICES + 1) + k0;
            t += w * (self.transmittance[i] * (1.0 - fk) + self.transmittance[i + 1] * fk);
            let (a, b) = (self.inscattered[i], self.inscattered[i + 1]);
            for (s, (a, b)) in s.iter_mut().zip(a.iter().zip(&b)) {
                *s += w * (a * (1.0 - fk) + b * fk);
            }
        }
        (t, s)
    }
}
