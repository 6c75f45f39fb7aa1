//! The camera: ray cast, lighting, smoke and sensor, into the frames the node publishes.

use crate::Intrinsics;
use crate::lighting::Lighting;
use crate::sensor;
use crate::smoke::{Medium, Smoke, ir_reading};
use crate::volume::{Tiles, Volume, Z_NEAR};
use gradeflow_scene::{Aabb, Kind, Ray, Snapshot, Vec3};
use image::{ImageBuffer, Rgb, imageops::fast_blur};
use noise::{NoiseFn, Perlin};

/// A rendered frame: RGB with and without smoke, depth, and the smoke reading.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// Row-major `[height, width, 3]` sRGB bytes, through smoke.
    pub rgb: Vec<u8>,
    /// The same view without smoke (same lights, same sensor, same noise draw), unless the
    /// camera was built [`without_clear_view`](Camera::without_clear_view).
    pub clear: Option<Vec<u8>>,
    /// Row-major `[height, width]` z-depth in metres, NaN where invalid.
    pub depth: Vec<f32>,
    /// The rig's IR particle reading ([`ir_reading`]).
    pub ir: f32,
    /// Mean transmission from the camera to the surface, over valid pixels (1 = clear).
    pub mean_transmission: f32,
}

/// A pinhole camera with a depth limit, and the surface texture it renders.
pub struct Camera {
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
    /// Depths beyond this are invalid (by default the radar's unambiguous range).
    pub max_depth: f32,
    texture: Perlin,
    clear_view: bool,
}

/// What a pixel's ray hit.
#[derive(Clone)]
struct Surface {
    position: Vec3,
    normal: Vec3,
    /// Albedo with the surface texture, linear RGB.
    albedo: [f32; 3],
    kind: Kind,
}

/// Share of the light small-angle forward scattering keeps near its original direction:
/// it arrives blurred instead of lost (for the phase function's g = 0.6).
const FORWARD_SHARE: f32 = 0.5;

impl Camera {
    /// A camera of `intrinsics` whose depth is invalid beyond `max_depth` metres.
    pub fn new(intrinsics: Intrinsics, max_depth: f32) -> Camera {
        Camera {
            intrinsics,
            max_depth,
            texture: Perlin::new(7),
            clear_view: true,
        }
    }

    /// The same camera, rendering no smoke-free view (a graph that does not use it saves the
    /// second sensor read-out).
    pub fn without_clear_view(self) -> Camera {
        Camera {
            clear_view: false,
            ..self
        }
    }

    /// Render `scene` in the smoke its building's schedule gives (peak extinction
    /// `max_beta`), with the IR reading that schedule gives the rig's sensor.
    pub fn render_scheduled(&self, scene: &Snapshot, max_beta: f32) -> (Smoke, Rendered) {
        let schedule = |t: f64| Smoke::for_frame(scene.building, t, max_beta);
        let smoke = schedule(scene.time_s);
        (smoke, self.render_with_history(scene, &smoke, schedule))
    }

    /// Render `scene` through `smoke`, held steady (the IR reading has always seen it).
    pub fn render(&self, scene: &Snapshot, smoke: &Smoke) -> Rendered {
        self.render_with_history(scene, smoke, |_| *smoke)
    }

    /// Render `scene` through `smoke`; `history` gives the smoke at earlier times, which the
    /// IR sensor's lag still reads.
    fn render_with_history(
        &self,
        scene: &Snapshot,
        smoke: &Smoke,
        history: impl Fn(f64) -> Smoke,
    ) -> Rendered {
        let k = &self.intrinsics;
        let n = k.width * k.height;
        let lighting = Lighting::new(scene, smoke.beta);
        let medium = Medium::new(smoke, scene);
        let pose = scene.pose;
        // Pass 1, the ray cast: each pixel's surface, and its z-depth (or the horizon's).
        let mut depth = vec![f32::NAN; n];
        let mut surface_z = vec![scene.horizon; n];
        let mut surfaces: Vec<Option<Surface>> = vec![None; n];
        for v in 0..k.height {
            for u in 0..k.width {
                let i = v * k.width + u;
                let d_sensor = k.ray_dir(u, v);
                let ray = Ray::new(pose.position, pose.to_world(d_sensor));
                let Some(h) = scene.cast(&ray, scene.horizon) else {
                    continue;
                };
                let obj = &scene.objects[h.object as usize];
                let p = ray.at(h.t);
                let z = h.t / d_sensor.length(); // distance along the optical axis
                surface_z[i] = z;
                if z <= self.max_depth {
                    depth[i] = z;
                }
                let tex = 1.0
                    + 0.12
                        * self
                            .texture
                            .get([p.x as f64 * 3.0, p.y as f64 * 3.0, p.z as f64 * 3.0])
                            as f32;
                surfaces[i] = Some(Surface {
                    position: p,
                    normal: h.normal,
                    albedo: obj.material.albedo.map(|a| a * tex),
                    kind: obj.kind,
                });
            }
        }
        // Pass 2, shading tile by tile with the lights that reach the tile's surfaces:
        // radiance (linear RGB) lit in clear air and through smoke.
        let mut clear = vec![0.0f32; n * 3];
        let mut lit = vec![0.0f32; n * 3];
        let tiles = Tiles::of(k);
        let mut tile_far = vec![Z_NEAR; tiles.len()];
        for (t, pixels) in tiles.iter().enumerate() {
            let mut bounds: Option<Aabb> = None;
            for &i in &pixels {
                tile_far[t] = tile_far[t].max(surface_z[i]);
                if let Some(s) = &surfaces[i] {
                    let b = bounds.get_or_insert(Aabb::new(s.position, s.position));
                    b.min = b.min.min(s.position);
                    b.max = b.max.max(s.position);
                }
            }
            let Some(bounds) = bounds else { continue };
            let near = lighting.near(&bounds);
            for &i in &pixels {
                let Some(s) = &surfaces[i] else { continue };
                let (in_clear, in_smoke) = near.surface(s.position, s.normal);
                let glow = near.emission(s.position, s.kind);
                for c in 0..3 {
                    clear[i * 3 + c] = s.albedo[c] * in_clear[c] + glow[c];
                    lit[i * 3 + c] = s.albedo[c] * in_smoke[c] + glow[c];
                }
            }
        }
        let mut mean_transmission = 1.0;
        let smoky = if smoke.beta > 0.0 {
            let volume = Volume::march(k, &pose, &medium, &lighting, &tile_far);
            let albedo = smoke.kind.albedo();
            let omega = (albedo[0] + albedo[1] + albedo[2]) / 3.0;
            let (near, wide) = (blurred(&lit, k, 1.5), blurred(&lit, k, 5.0));
            let (mut t_sum, mut t_n) = (0.0f64, 0usize);
            let mut out = vec![0.0f32; n * 3];
            for v in 0..k.height {
                for u in 0..k.width {
                    let i = v * k.width + u;
                    let (t, scattered) = volume.sample(u, v, surface_z[i]);
                    if !depth[i].is_nan() {
                        t_sum += t as f64;
                        t_n += 1;
                    }
                    // Forward-scattered light: what survives extinction less the share
                    // scattered out of the beam at small angles, arriving blurred over a
                    // wider footprint the thicker the smoke.
                    let tau = -t.max(1e-12).ln();
                    let forward = (-tau * (1.0 - omega * FORWARD_SHARE)).exp() - t;
                    let w_wide = ((tau - 0.5) / 2.5).clamp(0.0, 1.0);
                    for (c, scattered) in scattered.iter().enumerate() {
                        let j = i * 3 + c;
                        let blurred = near[j] * (1.0 - w_wide) + wide[j] * w_wide;
                        out[j] = lit[j] * t + blurred * forward + scattered;
                    }
                }
            }
            if t_n > 0 {
                mean_transmission = (t_sum / t_n as f64) as f32;
            }
            out
        } else {
            lit
        };
        // One sensor, one noise draw for both views: without smoke they are the same image.
        let seed = frame_seed(scene);
        let expose = |radiance: &[f32]| {
            sensor::read_out(radiance, k.width, k.height, sensor::meter(radiance), seed)
        };
        let rgb = expose(&smoky);
        Rendered {
            clear: self.clear_view.then(|| {
                // Without smoke both views are the same radiance through the same noise.
                if smoke.beta > 0.0 {
                    expose(&clear)
                } else {
                    rgb.clone()
                }
            }),
            rgb,
            depth,
            ir: ir_reading(scene, history, seed),
            mean_transmission,
        }
    }
}

/// The seed of a frame's random draws (sensor noise, IR noise): per building and scene
/// instant, so the same instant renders the same at any frame rate.
fn frame_seed(scene: &Snapshot) -> u64 {
    scene.building.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ scene.time_s.to_bits()
}

/// `radiance` (linear RGB, `[h, w, 3]`) under a Gaussian blur of `sigma` pixels.
fn blurred(radiance: &[f32], k: &Intrinsics, sigma: f32) -> Vec<f32> {
    let image =
        ImageBuffer::<Rgb<f32>, _>::from_raw(k.width as u32, k.height as u32, radiance.to_vec())
            .expect("a [h, w, 3] buffer");
    fast_blur(&image, sigma).into_raw()
}
